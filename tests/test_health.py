"""The diverged-critic check: the soft-return bound and the TD-error scale, on hand-made and committed metrics."""

from __future__ import annotations

import json
import math
from pathlib import Path

from ifobench.harness.health import cell_divergence, critic_divergence

REPO = Path(__file__).resolve().parents[1]


def _record(step: int, q: float, critic_loss: float = 0.1, alpha: float = 0.1, reward: float = 0.5) -> dict:
    entropy = -4.0
    return {"env_steps": step, "actor_loss": -q - alpha * entropy, "alpha": alpha, "entropy": entropy,
            "critic_loss": critic_loss, "reward": reward}


def test_a_critic_within_the_soft_return_bound_is_healthy():
    # bound = (0.5 + 1.0 * 4 log 2) / 0.01 = 327.3 with the initial alpha 1.0
    assert critic_divergence([_record(s, 300.0) for s in range(1000, 100_001, 1000)]) is None


def test_q_above_the_soft_return_bound_is_flagged_where_it_happens():
    records = [_record(s, 330.0 if s == 40_000 else 30.0) for s in range(1000, 100_001, 1000)]
    message = critic_divergence(records)
    bound = (0.5 + 4 * math.log(2)) / 0.01
    assert message == f"soft Q 330 above the bound {bound:.3g} the reward allows at 40000 env steps"
    assert critic_divergence(records, gamma=0.995) is None  # the bound doubles with 1/(1 - gamma)


def test_a_critic_loss_that_keeps_growing_is_flagged_and_a_single_spike_is_not():
    steady = [_record(s, 10.0, critic_loss=0.1) for s in range(3000, 13_000, 1000)]
    growing = [_record(s, 10.0, critic_loss=loss) for s, loss in zip(range(13_000, 17_000, 1000), (20, 30, 40, 50))]
    message = critic_divergence(steady + growing)
    assert message == "critic loss 40, over 100x its earlier median 0.1 for 3 records in a row, at 15000 env steps"
    spike = [_record(13_000, 10.0, critic_loss=50.0), _record(14_000, 10.0, critic_loss=0.1)]
    assert critic_divergence(steady + spike + steady[:3]) is None
    assert critic_divergence([_record(s, 10.0, critic_loss=1e6) for s in (1000, 2000)]) is None  # warm-up


def test_cells_without_sac_metrics_are_not_flagged():
    assert critic_divergence([]) is None
    assert critic_divergence([{"env_steps": 5000, "loss": 1e9}]) is None


def test_the_committed_diverged_push_cell_is_flagged_and_its_neighbours_are_not():
    results = REPO / "leaderboard/results/cpu/gail/push-v3"
    assert "critic loss 152, over 100x" in cell_divergence(json.loads((results / "seed-1.json").read_text()))
    assert cell_divergence(json.loads((results / "seed-2.json").read_text())) is None


def test_sac_cells_of_an_older_rl_core_are_stale_and_others_are_not():
    from ifobench.harness.health import RL_CORE_VERSION, old_core

    committed = json.loads((REPO / "leaderboard/results/cpu/gail/push-v3/seed-2.json").read_text())
    assert "rl_core" not in committed["provenance"] and old_core(committed) == 1
    committed["provenance"]["rl_core"] = RL_CORE_VERSION
    assert old_core(committed) is None
    bc = json.loads((REPO / "leaderboard/results/cpu/bc/push-v3/seed-2.json").read_text())
    assert old_core(bc) is None  # behaviour cloning does not train on the SAC core
