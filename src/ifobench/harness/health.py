"""Is a trained cell's critic sane? A diverged SAC critic can end in a plausible-looking 0.00; this check reads the
training metrics a result keeps and flags the cell, so that the leaderboard marks it instead of ranking it silently.

For SAC (Haarnoja et al. 2018) with reward r and temperature alpha, the soft value of any policy obeys
``Q(s, a) <= (r_max + alpha_max |A| log 2) / (1 - gamma)``: the entropy of a tanh-squashed policy on [-1, 1]^|A| is
at most |A| log 2 (the uniform one's). Signals read from every logged record after warm-up:

- **TD error growth**, where the reward's largest value is not known: the critic loss (``1/2 sum_i E[(Q_i - y)^2]``
  over two critics, the mean squared TD error) above ``LOSS_GROWTH`` times the median of the cell's earlier records
  after warm-up, ``SUSTAINED`` records in a row. A TD error is a one-step quantity: a fitted critic's stays near its
  own level, a diverging one's grows with its Q values. It also grows when the reward's spread does, so where the Q
  range below is known it is not used: ebm-ifo's milder-clip reach-v3 probe on core 5 saw a reward of exactly -3 on
  every replayed step for 45k steps (TD error median 0.0017), then unclipped rewards (TD error 0.17) with its Q max
  rising from -244 to -92, inside its bound.
- **Q range, where the reward's largest value is known** (a cell that logs each batch's ``reward_max``, or one
  whose reward is Meta-World's scaled by ``reward_scale``: Meta-World's rewards lie in [0, 10]): the largest Q the
  critics give a replayed (s, a) (``q_max``, else the policy's soft Q) above the bound, with alpha_max the largest
  temperature of the last ``ALPHA_WINDOW`` records (or the fixed one). Above ``FAR`` times the bound for the last
  ``SUSTAINED`` records and more, to the end of training, the critic counts as diverged; above the bound for
  ``SUSTAINED`` records in a row otherwise, it is **overestimated**: reported with where and by how much, not
  marked diverged (SAC's critics overestimate, and come back, Fujimoto et al. 2018). The overestimation test takes
  r_max as logged, so a reward that is never positive (the energy family's) gets a bound below 0; the divergence
  test takes it no lower than 0, so that ``FAR`` times the bound stays above the bound. An overestimate is a run
  that peaks above the Q of each of the ``SUSTAINED`` records before it: a critic starts near 0, and on a reward
  below 0 it comes down to its fixed point more slowly than the bound falls with the temperature (ebm-ifo's
  milder-clip reach-v3 probe on core 4: every reward -3, Q max -64 at 10k and -250 at 100k, noisy by about 20 from
  one record to the next, against a bound of -238 from 25k), so it is above the bound while falling, not rising.
- **Q scale, where it is not**: the policy's soft Q, ``-actor_loss - alpha * entropy``, above the bound with
  r_max the largest |mean batch reward| logged and alpha_max counting the initial temperature. This is loose (the
  batch mean is far below the largest reward, and the initial temperature is far above the late ones), so it only
  catches gross divergence; the TD test carries the rest.

Only metrics every SAC-based cell has logged since the first grid are required (``actor_loss``, ``alpha``,
``entropy``, ``critic_loss``, ``reward``), so committed cells are checked too. Cells without them (BC, references)
are not SAC cells and are never flagged.
"""

from __future__ import annotations

import math
import statistics
from typing import Any

RL_CORE_VERSION = 5
"""Version of the shared SAC core's numerics, recorded in every result's provenance as ``rl_core``. A SAC cell
trained on an older core is stale when a later version changed cells like it: ``bench run`` trains it again, the
leaderboard marks it, and ``verify --retrain`` refuses it (the code that made it is at its recorded commit).

1. (results without ``rl_core``) the observation normaliser divided by sqrt(var + 1e-8): push-v3's critics diverged.
2. an observation std floor of 1e-2 (``ifobench.rl.normalizer.STD_FLOOR``, issue 26).
3. the learned reward (discriminator or energy) seeds from its own stream, ``stream_seed(seed, "reward")``
   (``ifobench.rl.seeding``), no longer from the agent's seed; only cells with a learned reward change.
4. the observation std floor lowered to 1e-3, chosen on validation goals (door-open-v3 lost its door's input gain
   at 1e-2; issue 26).
5. LayerNorm in the critics (RLPD, Ball et al. 2023; ``SACConfig.critic_layer_norm``), chosen on validation goals by
   a rule fixed before its runs (issue 19: button-press-topdown-v3's critic diverged at the 1e-3 floor;
   ``perf/results/sac_sanity-critic-layer-norm.txt``).
"""
LEARNED_REWARD_ONLY = frozenset({3})
"""core versions that changed only cells whose reward is learned, not cells on the environment's own reward"""
ACT_DIM = 4
LOSS_GROWTH = 100.0
"""how many times its earlier median the critic loss may grow before the cell counts as diverged"""
MIN_HISTORY = 5
"""records after warm-up before the growth is judged"""
SUSTAINED = 3
"""records in a row the growth must last: a reward that changes its scale (AIRL's, early) gives single spikes"""
WARMUP_STEPS = 2000
"""records up to this many env steps are skipped: the first update sees an untrained critic"""
REQUIRED = ("actor_loss", "alpha", "entropy", "critic_loss", "reward")
ALPHA_WINDOW = 20
"""records (20k env steps at the default logging) over which the largest temperature counts towards the bound"""
FAR = 2.0
"""how many times the bound a critic's largest Q must stay above, to the end of training, to count as diverged"""
META_WORLD_REWARD_MAX = 10.0
"""Meta-World's v3 rewards lie in [0, 10]; a cell with ``reward_scale`` trains on them times that scale"""


def is_sac_cell(record: dict[str, Any]) -> bool:
    """Whether the cell trained on the SAC core: its training metrics hold the core's losses."""
    return any(all(k in m for k in REQUIRED) for m in record.get("train_metrics") or [])


def learns_reward(record: dict[str, Any]) -> bool:
    """Whether the cell's reward is learned: it is unless the submission is given the environment's dense reward."""
    return "dense_reward" not in (record.get("submission") or {}).get("privileges", ())


def old_core(record: dict[str, Any], current: int = RL_CORE_VERSION) -> int | None:
    """The RL core version a SAC cell was trained on, when a version after it, up to ``current``, changed cells
    like it; None otherwise."""
    version = (record.get("provenance") or {}).get("rl_core", 1)
    later = range(version + 1, current + 1)
    changed = any(v not in LEARNED_REWARD_ONLY or learns_reward(record) for v in later)
    return version if is_sac_cell(record) and changed else None


def _sac_table(record: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    hyper = record.get("submission", {}).get("hyperparameters") or {}
    return hyper, hyper.get("sac") or {}


def cell_divergence(record: dict[str, Any]) -> str | None:
    """``critic_divergence`` of a result record, with the gamma and temperatures of its ``sac`` table."""
    hyper, sac = _sac_table(record)
    return critic_divergence(record.get("train_metrics") or [], sac.get("gamma", 0.99), sac.get("init_alpha", 1.0),
                             sac.get("fixed_alpha"), hyper.get("reward_scale"))


def cell_overestimation(record: dict[str, Any]) -> str | None:
    """``critic_overestimation`` of a result record."""
    hyper, sac = _sac_table(record)
    return critic_overestimation(record.get("train_metrics") or [], sac.get("gamma", 0.99), sac.get("fixed_alpha"),
                                 hyper.get("reward_scale"))


def _records(train_metrics: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [m for m in train_metrics if all(k in m for k in REQUIRED)]


def _q(m: dict[str, Any]) -> float:
    return m["q_max"] if "q_max" in m else -m["actor_loss"] - m["alpha"] * m["entropy"]


def _range_runs(records: list[dict[str, Any]], gamma: float, fixed_alpha: float | None, reward_scale: float | None,
                factor: float = 1.0, r_floor: float = -math.inf,
                rising: bool = False) -> list[list[tuple[dict[str, Any], float, float]]] | None:
    """Runs of at least ``SUSTAINED`` records whose largest Q is above ``factor`` times the bound, each a list of
    (record, Q, bound), with the reward's largest value taken no lower than ``r_floor``; with ``rising``, only runs
    that peak above the Q of each of the ``SUSTAINED`` records before them. None when the reward's largest value is
    not known."""
    if not any("reward_max" in m for m in records) and reward_scale is None:
        return None
    runs, current, r_max = [], [], r_floor

    def close(i: int) -> None:
        start = i - len(current)
        before = max((_q(m) for m in records[max(0, start - SUSTAINED): start]), default=-math.inf)
        if len(current) >= SUSTAINED and (not rising or max(q for _, q, _ in current) > before):
            runs.append(list(current))
        current.clear()

    for i, m in enumerate(records):
        r_max = max(r_max, m.get("reward_max", -math.inf),
                    META_WORLD_REWARD_MAX * reward_scale if reward_scale is not None else -math.inf)
        if m.get("env_steps", 0) <= WARMUP_STEPS or r_max == -math.inf:
            continue
        window = records[max(0, i - ALPHA_WINDOW + 1): i + 1]
        alpha = fixed_alpha if fixed_alpha is not None else max(w["alpha"] for w in window)
        bound = (r_max + alpha * ACT_DIM * math.log(2.0)) / (1.0 - gamma)
        q = _q(m)
        if q > factor * bound:
            current.append((m, q, bound))
            continue
        close(i)
    close(len(records))
    return runs


def critic_overestimation(train_metrics: list[dict[str, Any]], gamma: float = 0.99, fixed_alpha: float | None = None,
                          reward_scale: float | None = None) -> str | None:
    """None unless the critics' largest Q was above the bound the reward allows for ``SUSTAINED`` records in a row
    without the cell counting as diverged; then one line saying where and by how much."""
    records = _records(train_metrics)
    runs = _range_runs(records, gamma, fixed_alpha, reward_scale, rising=True) if records else None
    if not runs or critic_divergence(train_metrics, gamma, fixed_alpha=fixed_alpha, reward_scale=reward_scale):
        return None
    out = [x for run in runs for x in run]
    peak = max(out, key=lambda x: x[1])
    checked = sum(m.get("env_steps", 0) > WARMUP_STEPS for m in records)
    to_end = ", to the end" if runs[-1][-1][0] is records[-1] else ""
    return (f"Q max above the bound the reward allows in {len(out)} of {checked} records ({len(runs)} run"
            f"{'s' if len(runs) > 1 else ''} of {SUSTAINED} or more, {runs[0][0][0]['env_steps']} to {runs[-1][-1][0]['env_steps']} env steps{to_end}); "
            f"peak {peak[1]:.3g} against {peak[2]:.3g} at {peak[0]['env_steps']}")


def critic_divergence(train_metrics: list[dict[str, Any]], gamma: float = 0.99, init_alpha: float = 1.0,
                      fixed_alpha: float | None = None, reward_scale: float | None = None) -> str | None:
    """None for a healthy (or non-SAC) cell, else one line saying where and how its critic left the reward's range.
    ``init_alpha`` counts towards the loose bound's alpha_max: a record list may start after the temperature has
    fallen."""
    records = _records(train_metrics)
    if not records:
        return None
    runs = _range_runs(records, gamma, fixed_alpha, reward_scale, FAR, r_floor=0.0)
    if runs and runs[-1][-1][0] is records[-1]:
        m, q, bound = max(runs[-1], key=lambda x: x[1])
        return (f"Q max over {FAR:g}x the bound the reward allows from {runs[-1][0][0]['env_steps']} env steps to the "
                f"end of training (peak {q:.3g} against {bound:.3g} at {m['env_steps']})")
    if runs is not None:
        return None  # the Q range is the direct test; the TD error's growth also measures a change of the reward's spread
    r_max = max(abs(m["reward"]) for m in records)
    alpha_max = fixed_alpha if fixed_alpha is not None else max(init_alpha, *(m["alpha"] for m in records))
    q_bound = (r_max + alpha_max * ACT_DIM * math.log(2.0)) / (1.0 - gamma)
    losses: list[float] = []
    run = 0
    for m in records:
        if m.get("env_steps", 0) <= WARMUP_STEPS:
            continue
        q = -m["actor_loss"] - m["alpha"] * m["entropy"]
        if q > q_bound:
            return f"soft Q {q:.3g} above the bound {q_bound:.3g} the reward allows at {m['env_steps']} env steps"
        if len(losses) >= MIN_HISTORY:
            median = statistics.median(losses)
            run = run + 1 if m["critic_loss"] > LOSS_GROWTH * median else 0
            if run == SUSTAINED:
                return (f"critic loss {m['critic_loss']:.3g}, over {LOSS_GROWTH:g}x its earlier median {median:.3g} "
                        f"for {SUSTAINED} records in a row, at {m['env_steps']} env steps")
            if run:
                continue  # a growing loss does not raise its own baseline
        losses.append(m["critic_loss"])
    return None
