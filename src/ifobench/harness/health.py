"""Is a trained cell's critic sane? A diverged SAC critic can end in a plausible-looking 0.00; this check reads the
training metrics a result keeps and flags the cell, so that the leaderboard marks it instead of ranking it silently.

For SAC (Haarnoja et al. 2018) with reward r and temperature alpha, the soft value of any policy obeys
``Q(s, a) <= (r_max + alpha_max |A| log 2) / (1 - gamma)``: the entropy of a tanh-squashed policy on [-1, 1]^|A| is
at most |A| log 2 (the uniform one's). Two signals, both read from every logged record after warm-up:

- **Q scale**: the policy's soft Q, ``-actor_loss - alpha * entropy`` (the actor loss is
  ``E[alpha log pi - min Q]``), above that bound, with r_max the largest |mean batch reward| logged;
- **TD error growth**: the critic loss (``1/2 sum_i E[(Q_i - y)^2]`` over two critics, the mean squared TD
  error) above ``LOSS_GROWTH`` times the median of the cell's earlier records after warm-up, ``SUSTAINED`` records
  in a row. A TD error is a one-step quantity: a fitted critic's stays near its own level, a diverging one's grows
  with its Q values. A fixed multiple of the reward scale does not work as a threshold: the logged reward is a batch
  mean, far below the largest reward (push-v3's dense reward: mean 0.005, largest 1.0), so it flags healthy
  critics, and with the initial temperature in the scale it misses the divergence of push-v3 on RL core 1.

Only metrics every SAC-based cell has logged since the first grid are used (``actor_loss``, ``alpha``, ``entropy``,
``critic_loss``, ``reward``), so committed cells are checked too. Cells without them (BC, references) are not SAC
cells and are never flagged. Checked on the committed grid: only GAIL's push-v3 seed 1 is flagged; the push-v3
sanity run on RL core 2 is not.
"""

from __future__ import annotations

import math
import statistics
from typing import Any

RL_CORE_VERSION = 2
"""Version of the shared SAC core's numerics, recorded in every result's provenance as ``rl_core``. A SAC cell
trained on an older core is stale: ``bench run`` trains it again, the leaderboard marks it, and ``verify --retrain``
refuses it (the code that made it is at its recorded commit).

1. (results without ``rl_core``) the observation normaliser divided by sqrt(var + 1e-8): push-v3's critics diverged.
2. an observation std floor of 1e-2 (``ifobench.rl.normalizer.STD_FLOOR``, issue 26).
"""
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


def is_sac_cell(record: dict[str, Any]) -> bool:
    """Whether the cell trained on the SAC core: its training metrics hold the core's losses."""
    return any(all(k in m for k in REQUIRED) for m in record.get("train_metrics") or [])


def old_core(record: dict[str, Any]) -> int | None:
    """The RL core version a SAC cell was trained on, when it is older than this code's; None otherwise."""
    version = (record.get("provenance") or {}).get("rl_core", 1)
    return version if is_sac_cell(record) and version < RL_CORE_VERSION else None


def cell_divergence(record: dict[str, Any]) -> str | None:
    """``critic_divergence`` of a result record, with the gamma and initial temperature of its ``sac`` table."""
    sac = (record.get("submission", {}).get("hyperparameters") or {}).get("sac") or {}
    return critic_divergence(record.get("train_metrics") or [], sac.get("gamma", 0.99), sac.get("init_alpha", 1.0))


def critic_divergence(train_metrics: list[dict[str, Any]], gamma: float = 0.99, init_alpha: float = 1.0) -> str | None:
    """None for a healthy (or non-SAC) cell, else one line saying where and how its critic left the reward's range.
    ``init_alpha`` counts towards alpha_max: a record list may start after the temperature has fallen."""
    records = [m for m in train_metrics if all(k in m for k in REQUIRED)]
    if not records:
        return None
    r_max = max(abs(m["reward"]) for m in records)
    alpha_max = max(init_alpha, *(m["alpha"] for m in records))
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
