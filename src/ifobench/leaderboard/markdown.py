"""The markdown renderer: ``leaderboard/README.md`` from the computed ``SuiteStats``.

Per suite, the ``ifo`` and ``oracle`` tables follow each other and both show the ``reference`` rows (the scripted
expert and random) as bounds; the pairs of ``benchmark/comparisons.toml`` (such as GAIfO against GAIL, which differ
only in whether the discriminator reads the expert's actions) get a table of paired differences.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Collection, Mapping, Sequence
from typing import TYPE_CHECKING

from ifobench.envs import HORIZON
from ifobench.harness.health import RL_CORE_VERSION
from ifobench.leaderboard.cells import CEILING, EXPERT, REFERENCE, TRACKS, Explanation
from ifobench.leaderboard.stats import BOOTSTRAP_REPS, BOOTSTRAP_SEED, SuiteStats, cell_rates
from ifobench.leaderboard.tables import (
    DISTANCE_TITLE,
    DIVERGED_MARK,
    OVERESTIMATED_MARK,
    MISSING,
    OLD_CORE_MARK,
    Table,
    distance_table,
    interval,
    submission_metrics_table,
    task_entry,
    task_metrics_table,
    track_table,
)

if TYPE_CHECKING:
    from ifobench.leaderboard.plots import Plot


def _signed_interval(point: float, lo: float, hi: float) -> str:
    return f"{point:+.2f} [{lo:+.2f}, {hi:+.2f}]"


def _table_row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _table_head(header: list[str]) -> list[str]:
    """A markdown table's header line and its separator."""
    return [_table_row(header), "|" + " --- |" * len(header)]


def _table(table: Table) -> list[str]:
    """A computed table as markdown lines."""
    return [*_table_head(table.header), *(_table_row([e.text for e in row]) for row in table.rows)]


def render_track(stats: SuiteStats, track: str, explained: Collection[str] = ()) -> list[str]:
    """The markdown table of one track: its own submissions and the reference rows, in the ranking's order; a row in
    ``explained`` links to its measured explanation."""
    lines = [f"### Track `{track}`: {TRACKS[track]}", ""]
    if not any(r.track == track for r in stats.table.rows):
        lines += [f"No `{track}` submission yet.", ""]
    return [*lines, *_table(track_table(stats, track, explained)), ""]


def render_explanations(stats: SuiteStats, explanations: Mapping[str, Explanation]) -> list[str]:
    """The measured explanations of this suite's rows that have one (``leaderboard/explanations.toml``)."""
    present = [explanations[r.name] for r in stats.table.rows if r.name in explanations]
    if not present:
        return []
    lines = ["### Why these rows read as they do", ""]
    lines += [f"- **`{e.submission}`**: {e.finding} *Evidence*: {e.evidence}" for e in present]
    return [*lines, ""]


def render_notes(stats: SuiteStats) -> list[str]:
    """How each column is computed, and each submission's paper."""
    table = stats.table
    return [
        f"- Per task: success rate over the evaluation episodes of every seed present, pooled, with a 95% Wilson "
        f"score interval over those episodes (it does not count the spread between seeds: see **Per seed**); (n) is "
        f"the number of seeds; {MISSING} is a task with no result.",
        f"- **IQM** and **mean** of the per-seed success rates over all seeds and tasks, with 95% stratified "
        f"bootstrap intervals (rliable, percentile method, {BOOTSTRAP_REPS} replications, numpy seed "
        f"{BOOTSTRAP_SEED}); only for submissions with all {table.expected} cells ({len(table.tasks)} tasks x "
        f"{table.n_seeds} seeds), otherwise *incomplete*.",
        f"- **÷ expert**: mean success over tasks divided by `{EXPERT}`'s ({MISSING} until `{EXPERT}` has every seed of "
        f"every task); **÷ {CEILING}** the same against the RL ceiling, SAC on Meta-World's dense reward (a "
        f"privileged reference: no imitation submission can be given the reward).",
        f"- **cells**: cells present out of those expected; *diverged*{DIVERGED_MARK}: cells whose SAC critic left "
        f"the range the reward allows (see **Diverged cells**); a seed marked {OVERESTIMATED_MARK} in the per-seed table had an "
        f"overestimating critic that did not diverge (see **Overestimating critics**); *on an older RL core*{OLD_CORE_MARK}: SAC cells "
        f"trained before a change of the core's numerics that applies to them (now version {RL_CORE_VERSION}; version "
        "2, the observation std floor of issue 26, changed every SAC cell; version 3, the learned reward's own random "
        "stream, every cell with a learned reward, so not `sac-dense`; version 4, the std floor lowered to 1e-3, every "
        "SAC cell; version 5, LayerNorm in the critics, every SAC cell); they stand until re-run (`ifobench bench "
        "run` re-runs them).",
        "- **env steps**: training environment steps per cell (evaluation steps do not count); **wall-clock s**: "
        "train + evaluation seconds per cell; both are means over the cells present.",
        "- **Learning curves**: success on the suite's checkpoint goals (a spread subset of the 50 held-out goals) "
        "during training, mean over the seeds present; **best − final** is the drop from the best point to the "
        "last, mean over seeds.",
        "- **Sample efficiency and repeatability** come from the results alone; y_i is the success on the "
        "checkpoint goals at a cell's i-th curve point, s_i its env steps, and final its `evaluation.success_rate` "
        "on the evaluation goals; **final** is the mean over the cells present, and each other column a mean over "
        f"the cells that have it ({MISSING} where none has). **AUC**: the normalised area under the learning curve, "
        "the trapezoid rule over the recorded points divided by their step span, Σ_i (s_i − s_{i−1}) (y_i + "
        "y_{i−1}) / 2 / (s_last − s_first): a curve that holds y from its first point has AUC y, the steps before "
        "the first point do not count, and a one-point curve has its y. **half final at**: the first s_i with "
        "y_i ≥ final / 2 (none where final is 0 or the curve never gets there); (n) is the cells that have one.",
        "- **oscillation**: mean_i |y_i − y_{i−1}| over consecutive curve points (cells with two points or more). "
        "**seed IQR** and **seed std**: the spread of final success across a task's seeds, q75 − q25 (numpy's "
        "linear percentiles) and the sample standard deviation s_t (n_t − 1 in the denominator); per submission, "
        "pooled over its tasks: the mean of the task IQRs, and sqrt(Σ_t (n_t − 1) s_t² / Σ_t (n_t − 1)); only "
        f"over tasks with two seeds or more, otherwise {MISSING}.",
        f"- **Distance to the expert's states**: per evaluation episode, the exact earth mover's distance W1 = min_P "
        f"Σ_ij P_ij |x_i − y_j| (POT's `ot.emd2`, uniform weights, Euclidean ground cost) between the {HORIZON} states "
        "after each step of the policy's episode and of the scripted expert's on the same goal, each state the 6-d "
        "point of the hand's and the first object's positions (`obs[0:3]`, `obs[4:7]`), in centimetres; per task, "
        "the mean over every episode of the cells that recorded it ((n) of them), and **mean** over the suite's "
        f"tasks once every task has one ({MISSING}: no cell recorded it; `ifobench leaderboard reevaluate` adds it "
        f"to older cells). `{EXPERT}` is 0 by construction and `random` gives the far end. Positions in metres, not "
        "standardised: scaling each dimension by the expert's spread lets the dimensions it barely moves dominate.",
        "",
        "Papers:",
        *(f"- `{r.name}` ({r.track}): {r.paper}" for r in table.rows),
        "",
    ]


def _counts(values: list[str]) -> str:
    return ", ".join(f"`{v}` ({n} cell{'s' if n > 1 else ''})" for v, n in sorted(Counter(values).items()))


def render_provenance(stats: SuiteStats, results_label: str) -> list[str]:
    """The code, lock and suite versions the cells were produced with, and how to re-run any of them."""
    cells = stats.table.cells
    versions = sorted({c.suite_version for c in cells})
    commits = _counts([(c.git_commit or "unknown")[:12] + (" dirty" if c.git_dirty else "") for c in cells])
    locks = _counts([(c.lock_sha256 or "unknown")[:12] for c in cells])
    machines = _counts([c.machine for c in cells])
    evaluated = _counts([(c.eval_commit or "unknown")[:12] for c in cells])
    verify = f"ifobench leaderboard verify {results_label}"
    return [
        f"Provenance: suite version(s) {', '.join(map(str, versions))} (a cell is kept across versions only while "
        f"its demos, budget and evaluation are unchanged); trained at git commits {commits}; "
        f"final evaluation at git commits {evaluated}; "
        f"lock sha256 {locks}; machines {machines} (wall-clock compares only on one machine). "
        f"Every cell can be re-run with `{verify}/<suite>/<submission>/<task>/seed-<n>.json`, "
        f"for example `{verify}/{cells[0].relative.as_posix()}`.",
        "",
    ]


def render_curves(stats: SuiteStats) -> list[str]:
    """Learning curves of every trained submission: success on the checkpoint goals at each curve point, mean over
    the seeds present, and ``best - final`` (mean over seeds), a simple measure of how much training forgets."""
    if not stats.curves:
        return []
    steps = sorted({s for curve in stats.curves for s in curve.mean})
    header = ["submission", "task", "seeds", *(f"{s / 1000:g}k" for s in steps), "best − final"]
    lines = ["### Learning curves", "", *_table_head(header)]
    for curve in stats.curves:
        means = [f"{curve.mean[s]:.2f}" if s in curve.mean else MISSING for s in steps]
        lines.append(_table_row([f"`{curve.submission}`", f"`{curve.task}`", str(curve.seeds), *means,
                                 f"{curve.drop:.2f}"]))
    return [*lines, ""]


def render_metrics(stats: SuiteStats) -> list[str]:
    """Sample efficiency and repeatability: per submission in the ranking's order, then per submission and task."""
    lines = ["### Sample efficiency and repeatability", "", *_table(submission_metrics_table(stats))]
    return [*lines, "", *_table(task_metrics_table(stats)), ""]


def render_distances(stats: SuiteStats) -> list[str]:
    """How far each submission's visited states are from the expert's, per task, where a cell recorded it."""
    if not stats.distances:
        return []
    return [f"### {DISTANCE_TITLE}", "", *_table(distance_table(stats)), ""]


def render_comparisons(stats: SuiteStats) -> list[str]:
    """Every comparison whose two submissions both have cells in this suite: per task, the mean paired difference
    over the seeds both have; over the whole suite, once both are complete, the mean difference and P(first >
    second)."""
    if not stats.pairs:
        return []
    table = stats.table
    header = ["first − second", *(f"`{t}`" for t in table.tasks), "mean difference", "P(first > second)"]
    lines = ["### Paired comparisons", "", *_table_head(header)]
    for pair in stats.pairs:
        per_task = [f"{pair.per_task[t][0]:+.2f} ({pair.per_task[t][1]})"
                    + _marks(table, (pair.comparison.first, pair.comparison.second), t) if t in pair.per_task
                    else MISSING for t in table.tasks]
        if pair.points is None or pair.intervals is None:
            aggregates = ["incomplete"] * 2
        else:
            aggregates = [_signed_interval(pair.points[0], *pair.intervals[:, 0]),
                          interval(pair.points[1], *pair.intervals[:, 1])]
        lines.append(_table_row([f"`{pair.comparison.first}` − `{pair.comparison.second}`", *per_task, *aggregates]))
    return [
        *lines,
        "",
        *(f"- `{p.comparison.first}` − `{p.comparison.second}`: {p.comparison.question}" for p in stats.pairs),
        f"- Per task: mean over the seeds both have ((n) of them) of the difference in success rate. **mean "
        f"difference** over all seeds and tasks, and **P(first > second)**, the probability that a run of first beats "
        f"a run of second on a task, ties counting one half, mean over tasks (Agarwal et al. 2021): with 95% "
        f"stratified bootstrap intervals, the two submissions resampled independently (rliable, "
        f"{BOOTSTRAP_REPS} replications, numpy seed {BOOTSTRAP_SEED}); only once both have all {table.expected} "
        f"cells, otherwise *incomplete*. {DIVERGED_MARK}: a cell of either side on the task diverged; "
        f"{OLD_CORE_MARK}: the two sides' SAC cells on the task were trained on different RL cores.",
        "",
    ]


def _marks(table, names: tuple[str, ...], task: str) -> str:
    """† when a cell of ``names`` on ``task`` diverged, ‡ when their SAC cells there come from different RL cores."""
    cells = [c for c in table.cells if c.submission in names and c.task == task]
    cores = {c.rl_core for c in cells if c.rl_core is not None}
    return (DIVERGED_MARK if any(c.diverged for c in cells) else "") + (OLD_CORE_MARK if len(cores) > 1 else "")


def render_seeds(stats: SuiteStats) -> list[str]:
    """Each seed's success rate, so that the spread between seeds, which the pooled Wilson interval does not
    count, can be read off."""
    table = stats.table
    seeds, rates = cell_rates(table)
    marks = {(c.submission, c.task, c.seed): DIVERGED_MARK if c.diverged else OVERESTIMATED_MARK
             for c in table.cells if c.diverged or c.overestimated}
    header = ["submission", *(f"`{t}`" for t in table.tasks)]
    lines = [f"### Per seed (seeds {', '.join(map(str, seeds))})", "", *_table_head(header)]
    for name in sorted(r.name for r in table.rows):
        per_task = [" / ".join(f"{rates[name, t, s]:.2f}" + marks.get((name, t, s), "")
                               if (name, t, s) in rates else MISSING for s in seeds)
                    for t in table.tasks]
        lines.append(_table_row([f"`{name}`", *per_task]))
    return [*lines, ""]


def render_diverged(stats: SuiteStats) -> list[str]:
    """The cells whose SAC critic left the range the reward allows, each with the measured reason."""
    cells = [c for c in stats.table.cells if c.diverged]
    if not cells:
        return []
    return [
        f"### Diverged cells{DIVERGED_MARK}", "",
        "Their critic left the range the reward allows (`ifobench.harness.health`: Q over twice the soft-return bound "
        "(r_max + alpha_max |A| log 2) / (1 - gamma) to the end of training where r_max is known, the soft Q above "
        "the bound where it is not, or a critic loss over 100x its earlier median for 3 records in a row); their "
        "success says more about the RL core than about the method.", "",
        *(f"- `{c.submission}` `{c.task}` seed {c.seed}: {c.diverged}" for c in cells), "",
    ]


def render_overestimated(stats: SuiteStats) -> list[str]:
    """The cells whose SAC critic overestimated past the reward's bound for a while without diverging."""
    cells = [c for c in stats.table.cells if c.overestimated and not c.diverged]
    if not cells:
        return []
    return [
        f"### Overestimating critics{OVERESTIMATED_MARK}", "",
        "Where the reward's largest value is known (a logged `reward_max`, or Meta-World's reward x `reward_scale`), "
        "the critics' largest Q on a replayed batch was above the soft-return bound for 3 records or more in a row, "
        "but not over twice the bound to the end of training (`ifobench.harness.health`). SAC's critics "
        "overestimate and come back; the success is the trained policy's, and the runs say how far and how long.", "",
        *(f"- `{c.submission}` `{c.task}` seed {c.seed}: {c.overestimated}" for c in cells), "",
    ]


def render_ceiling(stats: SuiteStats) -> list[str]:
    """Every learned submission's pooled success per task divided by the RL ceiling's, on the tasks it has."""
    table = stats.table
    ceiling = next((r for r in table.rows if r.name == CEILING), None)
    if ceiling is None:
        return []
    tasks = [t for t in table.tasks if t in ceiling.tasks]
    header = ["submission", *(f"`{t}`" for t in tasks)]
    complete = {t for t in tasks if len(ceiling.tasks[t].seed_rates) == table.n_seeds}
    lines = [f"### Against the RL ceiling (`{CEILING}`)", "",
             f"Pooled success per task divided by `{CEILING}`'s, on the tasks where it has all {table.n_seeds} seeds "
             f"({MISSING} until then, and where it has 0), then `{CEILING}`'s own success with its seeds. Above 1: the "
             "method beats SAC given the true dense reward at the same budget. A ceiling near 0 makes a ratio large "
             "and unstable; the main table's ÷ column is a ratio of means over tasks for that reason.", "",
             *_table_head(header)]
    for row in sorted(table.rows, key=lambda r: r.name):
        if row.track == REFERENCE:
            continue
        ratios = [f"{row.tasks[t].rate / ceiling.tasks[t].rate:.2f}"
                  if t in row.tasks and t in complete and ceiling.tasks[t].rate > 0 else MISSING for t in tasks]
        lines.append(_table_row([f"`{row.name}`", *ratios]))
    diverged = {c.task for c in table.cells if c.submission == CEILING and c.diverged}
    lines.append(_table_row([f"`{CEILING}` success", *(task_entry(ceiling.tasks[t]).text
                                                      + (DIVERGED_MARK if t in diverged else "") for t in tasks)]))
    return [*lines, ""]


def render_plots(plots: Sequence[Plot], folder: str) -> list[str]:
    """Each plot embedded under its caption, linked relative to the markdown file."""
    if not plots:
        return []
    lines = ["### Plots", ""]
    for plot in plots:
        lines += [plot.caption, "", f"![{plot.file}]({folder}/{plot.file})", ""]
    return lines


def render(suites: list[SuiteStats], results_label: str, plots: Sequence[Plot] = (), plots_folder: str = "",
           explanations: Mapping[str, Explanation] | None = None) -> str:
    """The whole leaderboard: per suite, the ``ifo`` table, the ``oracle`` table, the measured explanations of rows
    that have one, the plots (``plots``, in
    ``plots_folder`` beside the markdown), the paired comparisons, the per-seed rates, the learning curves, the sample
    efficiency and repeatability, the distances to the expert's states, the notes and the provenance."""
    lines = ["# ifobench leaderboard", "", f"Written by `ifobench leaderboard build` from `{results_label}`.", ""]
    if not suites:
        lines += ["No results yet.", ""]
    for stats in suites:
        lines += [f"## Suite `{stats.table.name}`", ""]
        for track in TRACKS:
            lines += render_track(stats, track, explanations or {})
        lines += render_explanations(stats, explanations or {})
        lines += render_plots([p for p in plots if p.suite == stats.table.name], plots_folder)
        lines += render_comparisons(stats)
        lines += render_ceiling(stats) + render_seeds(stats) + render_diverged(stats) + render_overestimated(stats)
        lines += render_curves(stats) + render_metrics(stats) + render_distances(stats) + render_notes(stats)
        lines += render_provenance(stats, results_label)
    return "\n".join(lines)
