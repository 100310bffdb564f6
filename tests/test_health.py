"""The diverged-critic check: the soft-return bound and the TD-error scale, on hand-made and committed metrics."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

from ifobench.harness.health import cell_divergence, critic_divergence

REPO = Path(__file__).resolve().parents[1]
CELLS = json.loads((Path(__file__).parent / "data" / "health_cells.json").read_text())["cells"]


def committed(cell: str) -> dict:
    """A copy of a committed cell's training record (``SUBMISSION/TASK/seed-N``), frozen before later RL cores re-ran
    it."""
    return copy.deepcopy(CELLS[cell])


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
    assert "critic loss 152, over 100x" in cell_divergence(committed("gail/push-v3/seed-1"))
    assert cell_divergence(committed("gail/push-v3/seed-2")) is None


def test_sac_cells_of_an_older_rl_core_are_stale_and_others_are_not():
    from ifobench.harness.health import RL_CORE_VERSION, old_core

    gail = committed("gail/push-v3/seed-2")
    assert "rl_core" not in gail["provenance"] and old_core(gail) == 1
    gail["provenance"]["rl_core"] = RL_CORE_VERSION
    assert old_core(gail) is None
    bc = json.loads((REPO / "leaderboard/results/cpu/bc/push-v3/seed-2.json").read_text())
    assert old_core(bc) is None  # behaviour cloning does not train on the SAC core


def test_core_3_stales_learned_reward_cells_of_core_2_but_not_the_dense_reward_ceiling():
    """Core 3 changed only how the learned reward is seeded: a core-2 ``sac-dense`` cell (Meta-World's own
    reward) trains the same on core 3, a core-2 ``ndi`` cell does not; core 4's floor changes both."""
    from ifobench.harness.health import old_core

    ceiling, energy = committed("sac-dense/reach-v3/seed-1"), committed("ndi/reach-v3/seed-0")
    assert ceiling["provenance"]["rl_core"] == energy["provenance"]["rl_core"] == 2
    assert old_core(ceiling, current=3) is None and old_core(energy, current=3) == 2
    assert old_core(ceiling) == old_core(energy) == 2  # core 4's std floor changed every SAC cell
    ceiling["provenance"]["rl_core"] = 1
    assert old_core(ceiling, current=3) == 1  # core 2's std floor changed every SAC cell


def _known(step: int, q_max: float, alpha: float = 0.01, reward_max: float = 1.0) -> dict:
    """A record of a cell that logs its batch's largest reward and Q (the bound is then (1 + 0.01 * 4 log 2) / 0.01
    = 102.8)."""
    return {**_record(step, 20.0, alpha=alpha), "q_max": q_max, "reward_max": reward_max}


def test_where_the_reward_bound_is_known_a_passing_overestimate_is_reported_and_not_marked_diverged():
    from ifobench.harness.health import critic_overestimation

    records = [_known(s, 300.0 if 40_000 <= s <= 45_000 else 50.0) for s in range(1000, 100_001, 1000)]
    assert critic_divergence(records) is None
    assert critic_overestimation(records) == ("Q max above the bound the reward allows in 6 of 98 records (1 run of 3 "
                                              "or more, 40000 to 45000 env steps); peak 300 against 103 at 40000")
    blip = [_known(s, 300.0 if s in (40_000, 41_000) else 50.0) for s in range(1000, 100_001, 1000)]
    assert critic_overestimation(blip) is None  # two records are not a run


def test_where_the_reward_bound_is_known_q_over_twice_it_to_the_end_is_diverged():
    from ifobench.harness.health import critic_overestimation

    records = [_known(s, 50.0 if s < 90_000 else 250.0) for s in range(1000, 100_001, 1000)]
    assert critic_divergence(records) == ("Q max over 2x the bound the reward allows from 90000 env steps to the end "
                                          "of training (peak 250 against 103 at 90000)")
    assert critic_overestimation(records) is None  # one mark per cell: the stronger
    # the temperature of the last 20 records counts, not the initial one: at alpha 1 the bound would be 377
    hot_then_cold = [_known(s, 50.0, alpha=1.0) for s in range(1000, 30_000, 1000)]
    cold = [_known(s, 250.0) for s in range(30_000, 60_001, 1000)]
    assert critic_divergence(hot_then_cold + cold) is not None
    assert critic_divergence(hot_then_cold + cold, fixed_alpha=1.0) is None


def test_meta_worlds_reward_scale_gives_the_bound_for_cells_that_did_not_log_reward_max():
    """sac-dense's committed cells: reach-v3 seed 2 diverged; seed 1's critic overestimated (Q max 415 at 27k
    against a bound near 134) and came back; the dense reward x 0.1 is at most 1 a step."""
    from ifobench.harness.health import cell_overestimation

    seed1, seed2 = committed("sac-dense/reach-v3/seed-1"), committed("sac-dense/reach-v3/seed-2")
    assert cell_divergence(seed2).startswith("Q max over 2x the bound")
    assert cell_divergence(seed1) is None and "peak 415 against 134 at 27000" in cell_overestimation(seed1)


def test_below_zero_rewards_get_a_bound_below_zero_and_a_critic_rising_past_it_is_reported():
    """The energy family's rewards are never positive: the committed sharper-energy door-open-v3 probe's batch rewards
    are at most -0.22, so its critic may not exceed about -8, yet its largest Q jumps from about -170 to +34 at
    95-98k. A bound floored at 0 (13.6) missed it."""
    from ifobench.harness.health import cell_overestimation

    cell = committed("ebm-ifo@sharper-energy/door-open-v3/seed-0")
    assert cell_divergence(cell) is None
    assert cell_overestimation(cell) == ("Q max above the bound the reward allows in 4 of 98 records (1 run of 3 or "
                                         "more, 95000 to 98000 env steps); peak 34.5 against -7.96 at 98000")
    rising = [_known(s, 30.0 if 95_000 <= s <= 97_000 else -170.0, reward_max=-0.2) for s in range(1000, 100_001, 1000)]
    assert "95000 to 97000 env steps); peak 30 against -17.2" in cell_overestimation({"train_metrics": rising})


def test_a_critic_still_coming_down_to_a_fixed_point_below_zero_is_not_an_overestimate():
    """On a reward of -3 every step (the committed milder-clip reach-v3 probe of core 4) the critic starts near 0 and
    falls to about -300 more slowly than the bound falls with the temperature: above the bound, but falling."""
    from ifobench.harness.health import cell_overestimation

    cell = committed("ebm-ifo@milder-clip/reach-v3/seed-0 (core 4)")
    assert cell_divergence(cell) is None and cell_overestimation(cell) is None
    falling = [_known(s, -3.0 * s / 1000.0, reward_max=-3.0) for s in range(1000, 100_001, 1000)]
    assert cell_overestimation({"train_metrics": falling}) is None  # above the bound of -297 throughout
    assert critic_divergence(falling) is None


def test_where_the_q_range_is_known_a_growing_td_error_with_q_inside_it_is_not_divergence():
    """The committed milder-clip reach-v3 probe on core 5: every replayed reward exactly -3 (the clip) for 45k steps,
    so the critic's TD error had a median of 0.0017; then unclipped rewards, a TD error of 0.17, and a Q max rising
    from -244 to -92 inside its bound. The TD test, made for cells whose bound is not known, read it as divergence."""
    from ifobench.harness.health import cell_overestimation

    cell = committed("ebm-ifo@milder-clip/reach-v3/seed-0 (core 5)")
    assert cell_divergence(cell) is None and cell_overestimation(cell) is None
    unknown = copy.deepcopy(cell["train_metrics"])
    for m in unknown:
        m.pop("reward_max", None), m.pop("q_max", None)
    assert cell_divergence({"train_metrics": unknown}).startswith("critic loss 0.171, over 100x its earlier median")
