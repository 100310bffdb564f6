"""The distribution-match metric: W1 between a policy's and the scripted expert's positions on the same goal."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from ifobench.envs import MetaWorldTask
from ifobench.harness.distribution import positions, w1
from ifobench.harness.evaluate import run_group
from ifobench.harness.submission import load_submission

REPO = Path(__file__).resolve().parents[1]


def test_w1_by_hand():
    # the optimal matching pairs (0, 0)-(0, 4) and (3, 0)-(3, 4): 4; pairing by index would give 5, all pairs 4.5
    assert w1(np.array([[0.0, 0.0], [3.0, 0.0]]), np.array([[3.0, 4.0], [0.0, 4.0]])) == pytest.approx(4.0)
    # 1-d, masses 1/2, 1/2 at 0, 1 against 2/3, 1/3 at 0, 3: the integral of |F - G| is 1/6 * 1 + 1/3 * 2 = 5/6
    assert w1(np.array([[0.0], [1.0]]), np.array([[0.0], [0.0], [3.0]])) == pytest.approx(5 / 6)
    points = np.random.default_rng(0).normal(size=(50, 6))
    assert w1(points, points[::-1].copy()) == 0.0


def test_positions_are_the_hand_and_the_first_object_in_metaworlds_observation():
    assert positions(np.arange(39.0)).tolist() == [0, 1, 2, 4, 5, 6]
    env = MetaWorldTask("push-v3", 2027)
    obs, _ = env.reset(options={"goal": 3})
    hand, puck = positions(obs)[:3], positions(obs)[3:]
    assert hand == pytest.approx(env._env.get_endeff_pos()) and puck == pytest.approx(env._env._get_pos_objects())
    assert not np.allclose(puck, obs[36:39])  # the goal is elsewhere


def test_the_expert_is_at_distance_zero_from_itself_and_random_is_far():
    demos = SimpleNamespace(tasks=["reach-v3"])
    expert, random = (load_submission(REPO / "baselines" / name).make_method().train(demos, None, 0, 0, None)
                      for name in ("expert", "random"))
    assert [e.expert_w1_m for e in run_group(expert, "reach-v3", 2027, [0, 1])] == [0.0, 0.0]
    assert all(e.expert_w1_m > 0.05 for e in run_group(random, "reach-v3", 2027, [0, 1]))
