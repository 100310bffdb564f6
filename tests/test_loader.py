"""``load_demos``: in-memory tensors, (s, s') pairs and windows that never cross an episode boundary."""

from __future__ import annotations

import pytest
import torch

from ifobench.data import DatasetError, load_demos


def test_transitions_stay_inside_episodes(scripted_dataset):
    demos = load_demos(scripted_dataset)
    assert demos.states.shape == (2000, 39) and demos.states.dtype == torch.float32
    assert demos.num_episodes == 4 and demos.num_transitions == 2000 - 4
    assert demos.actions is None
    s, s_next = demos.transitions()
    # observation[18:36] of s' holds the previous frame, i.e. s[0:18]
    torch.testing.assert_close(s_next[:, 18:36], s[:, :18])
    g = torch.Generator().manual_seed(0)
    s, s_next = demos.sample_transitions(4096, generator=g)
    torch.testing.assert_close(s_next[:, 18:36], s[:, :18])


def test_windows_never_cross_episodes(scripted_dataset):
    demos = load_demos(scripted_dataset)
    windows = demos.sample_windows(16, 2048, generator=torch.Generator().manual_seed(1))
    assert windows.shape == (2048, 16, 39)
    torch.testing.assert_close(windows[:, 1:, 18:36], windows[:, :-1, :18])
    starts = demos.window_starts(500)
    assert starts.tolist() == [0, 500, 1000, 1500]
    with pytest.raises(ValueError, match="no episode has 501 frames"):
        demos.window_starts(501)


def test_actions_only_when_asked_and_present(scripted_dataset, state_only_dataset):
    demos = load_demos(scripted_dataset, with_actions=True)
    s, a, s_next = demos.sample_transitions(8)
    assert a.shape == (8, 4) and bool((a.abs() <= 1).all())
    with pytest.raises(DatasetError, match="no 'action' column"):
        load_demos(state_only_dataset, with_actions=True)
