"""Design probes: variants of one submission, each a single documented change of its hyperparameters, scored on a
suite's validation goals only (issue 19's protocol: every design choice is made there, never on the evaluation goals).

A probe file (``validation/probes/<family>.toml``) is written before any of its probes is run::

    submission = "baselines/gaifo"     # the submission the variants change
    suite = "cpu"
    tasks = ["reach-v3", "push-v3"]
    seeds = [0]
    confirm_seeds = [1, 2]              # where a winner on ``seeds`` is run again beside the reference
    reference = "as-committed"          # the probe the others are compared with

    [[probe]]
    name = "as-committed"
    why = "the submission as it is"

    [[probe]]
    name = "one-centred-penalty"
    why = "DAC's penalty form ..."
    set = { discriminator = { penalty_target = 1.0 } }

Once a winner is adopted into the submission, the reference takes the change out again with ``unset`` (a list of
dotted hyperparameter names, such as ``unset = ["energy.action_noise"]``), so that it stays what was probed.

Each probe runs as the submission named ``<submission>@<probe>`` with ``set`` merged into its hyperparameters, through
the same runner, into the validation results tree; ``probe_table`` writes what each probe scored beside the reference.
Each cell's critic is checked as the leaderboard checks it (``harness.health``): a diverged one is marked † and its
probe is not a winner, an overestimating one is marked °, with what was found listed under the table.
A probe whose interval is above the reference's on a task and below it on none is a *winner*; with ``confirm_seeds``
it is adopted only if, run on those seeds too (``bench probe --confirm``), its mean success over all the seeds is
above the reference's on every task: a Wilson interval counts evaluation noise, not the spread between seeds. The
verdict is given before the last confirmation cells have run when none of their results could change it.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ifobench.data.tomlfile import read_toml
from ifobench.harness.check import check_result
from ifobench.harness.errors import ProtocolError
from ifobench.harness.health import cell_divergence, cell_overestimation, old_core
from ifobench.harness.results import REPO_ROOT, VALIDATION_DIR, made_with, read_result, result_path
from ifobench.harness.submission import Submission, load_submission
from ifobench.harness.suite import Suite

PROBE_KEYS = {"name", "why", "set", "unset"}
FILE_KEYS = {"submission", "suite", "tasks", "seeds", "confirm_seeds", "reference", "probe"}


@dataclass(frozen=True)
class Probe:
    name: str
    why: str
    changes: dict[str, Any]
    submission: Submission
    removed: tuple[str, ...] = ()


@dataclass(frozen=True)
class ProbePlan:
    path: Path
    suite: str
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    reference: str
    probes: tuple[Probe, ...]
    confirm_seeds: tuple[int, ...] = ()


def merged(base: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``changes`` written into it, table by table."""
    out = copy.deepcopy(base)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merged(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def without(base: dict[str, Any], dotted: str, where: str) -> dict[str, Any]:
    """``base`` without the key ``dotted`` names (``"energy.action_noise"``), which it must have."""
    out = copy.deepcopy(base)
    *tables, key = dotted.split(".")
    inner = out
    for table in tables:
        inner = inner.get(table) if isinstance(inner, dict) else None
    if not isinstance(inner, dict) or key not in inner:
        raise ProtocolError(f"{where}: field 'unset': the submission has no hyperparameter '{dotted}'")
    del inner[key]
    return out


def load_probes(path: str | Path) -> ProbePlan:
    """Read and check a probe file: every probe names itself and says why, and its changed submission builds."""
    path = Path(path)
    raw = read_toml(path)
    raw.check_unknown(FILE_KEYS)
    tasks, seeds = raw.get("tasks", list), raw.get("seeds", list)
    if not tasks or not seeds:
        raise ProtocolError(f"{path}: fields 'tasks' and 'seeds' must be non-empty lists")
    base = load_submission(REPO_ROOT / raw.get("submission", str))  # relative to the repository, like other paths here
    probes, names = [], set()
    for i, entry in enumerate(raw.tables("probe")):
        where = f"{path}: probe {i + 1}"
        entry.check_unknown(PROBE_KEYS)
        name, why, changes = entry.get("name", str), entry.get("why", str), entry.get("set", dict, {})
        if not name.replace("-", "").isalnum() or name in names:
            raise ProtocolError(f"{where}: field 'name' must be a new name of letters, digits and '-', got {name!r}")
        if not why.strip():
            raise ProtocolError(f"{where} ('{name}'): field 'why' must say why the probe is run")
        names.add(name)
        hyperparameters = merged(base.hyperparameters, changes)
        removed = tuple(entry.get("unset", list, []))
        for dotted in removed:
            hyperparameters = without(hyperparameters, dotted, f"{where} ('{name}')")
        variant = dataclasses.replace(base, name=f"{base.name}@{name}", hyperparameters=hyperparameters)
        try:
            variant.make_method()  # a key the method does not have fails here, before anything runs
        except ProtocolError as e:
            raise ProtocolError(f"{where} ('{name}'): {e}") from None
        probes.append(Probe(name, why.strip(), changes, variant, removed))
    reference = raw.get("reference", str)
    if reference not in names:
        raise ProtocolError(f"{path}: field 'reference': no probe is named '{reference}'")
    confirm = raw.get("confirm_seeds", list, [])
    if set(confirm) & set(seeds):
        raise ProtocolError(f"{path}: field 'confirm_seeds' must not repeat a seed of 'seeds'")
    return ProbePlan(path, raw.get("suite", str), tuple(tasks), tuple(seeds), reference, tuple(probes), tuple(confirm))


def _changes_text(changes: dict[str, Any], prefix: str = "") -> str:
    parts = []
    for key, value in changes.items():
        if isinstance(value, dict):
            parts.append(_changes_text(value, f"{prefix}{key}."))
        else:
            parts.append(f"`{prefix}{key} = {value!r}`")
    return ", ".join(parts)


def _shown(path: Path) -> str:
    """``path`` relative to the repository when it lies in it."""
    try:
        return Path(path).resolve().relative_to(REPO_ROOT).as_posix()
    except ValueError:
        return Path(path).as_posix()


def _interval(record: dict[str, Any]) -> tuple[float, float]:
    from ifobench.leaderboard import wilson_interval

    episodes = record["evaluation"]["episodes"]
    return wilson_interval(sum(e["success"] for e in episodes), len(episodes))


def _confirmation(probe: Probe, reference: Probe, plan: ProbePlan, cell) -> str:
    """The winner's mean success over all seeds against the reference's, per task, and whether it is adopted; until
    every seed is in, the means of the seeds there are (with their counts) and either the command that runs the rest
    or, when no result of the missing cells can change it, the verdict: their worst case for the probe (success 0)
    against their best for the reference (success 1) still puts it above on every task, or their best for the probe
    and worst for the reference cannot lift it above on some task."""
    seeds = [*plan.seeds, *plan.confirm_seeds]
    parts, above, unrun, unconfirmed = [], True, False, False
    decided_above, decided_below, missing = True, False, 0
    for task in plan.tasks:
        rates = []
        for who in (probe, reference):
            got = {s: r["evaluation"]["success_rate"] for s in seeds
                   if (r := cell(who, task, s)) is not None and old_core(r) is None}
            unrun |= any(s not in got for s in plan.seeds)
            unconfirmed |= any(s not in got for s in plan.confirm_seeds)
            rates.append(list(got.values()))
        if not all(rates):
            parts.append(f"{task} not run")
            continue
        means = [sum(r) / len(r) for r in rates]
        above &= means[0] > means[1]
        gaps = [len(seeds) - len(r) for r in rates]
        missing += sum(gaps)
        probe_sum, reference_sum = (sum(r) for r in rates)  # over the same seed count, sums order as means do
        decided_above &= probe_sum > reference_sum + gaps[1]
        decided_below |= probe_sum + gaps[0] <= reference_sum
        counts = "" if not any(gaps) else f" ({len(rates[0])} and {len(rates[1])} of {len(seeds)} seeds)"
        parts.append(f"{task} {means[0]:.2f} against {means[1]:.2f}{counts}")
    if unrun:
        verdict = (f"to run first: `ifobench bench probe {_shown(plan.path)} --only {probe.name} {reference.name}`, "
                   "then confirm")
    elif unconfirmed and decided_above:
        verdict = (f"**adopted**, decided with {missing} cell(s) unrun: at success 0 for the probe and 1 for the "
                   "reference they would still leave its mean above on every task")
    elif unconfirmed and decided_below:
        verdict = (f"not adopted, decided with {missing} cell(s) unrun: at success 1 for the probe and 0 for the "
                   "reference they would not lift its mean above on every task")
    elif unconfirmed:
        verdict = (f"to confirm: `ifobench bench probe {_shown(plan.path)} --confirm --only {probe.name} "
                   f"{reference.name}`")
    else:
        verdict = "**adopted**" if above else "not adopted"
    return f"mean over seeds {', '.join(map(str, seeds))}: " + "; ".join(parts) + f". {verdict}"


def probe_table(plan: ProbePlan, suite: Suite, results_dir: Path = VALIDATION_DIR) -> str:
    """A markdown table: each probe's validation success per task and seed with its 95% Wilson interval over the
    episodes, its learning curve, and whether its interval lies wholly above or below the reference's."""
    def cell(probe: Probe, task: str, seed: int) -> dict[str, Any] | None:
        """The probe's result, checked: consistent (``harness.check``), on the validation goals, and made with the
        probe's hyperparameters; a result that is not is refused rather than tabulated."""
        path = result_path(results_dir, suite.name, probe.submission.name, task, seed)
        record = read_result(path)
        if record is None:
            return None
        check_result(record, path)
        if record["evaluation"]["goal_seed"] != suite.evaluation.goal_seed:
            raise ProtocolError(f"{path}: scored on goal seed {record['evaluation']['goal_seed']}, not the "
                                f"validation goals ({suite.evaluation.goal_seed})")
        if not made_with(record["submission"], probe.submission.entry_point, probe.submission.hyperparameters):
            raise ProtocolError(f"{path}: made with other hyperparameters than probe '{probe.name}' sets now; "
                                "run it again (remove the file) or restore the probe")
        return record

    reference = next(p for p in plan.probes if p.name == plan.reference)
    verdicts: dict[str, list[str]] = {}
    health: list[str] = []
    diverged: set[str] = set()
    lines = [
        f"# Validation probes: {plan.probes[0].submission.name.split('@')[0]} on `{suite.name}` (goal seed "
        f"{suite.evaluation.goal_seed})",
        "",
        f"Written by `ifobench bench probe {_shown(plan.path)} --table` from `{_shown(results_dir)}`. Every probe was "
        "chosen before any was run. *vs reference*: **better** or **worse** when the 95% Wilson intervals do not "
        "overlap, else `=`. † the cell's critic diverged (its probe is not a winner), ° it overestimated "
        "(`ifobench.harness.health`).",
        "",
        "| probe | change | task | seed | success [95% CI] | vs reference | curve (success at each curve point) |",
        "|---|---|---|---|---|---|---|",
    ]
    for probe in plan.probes:
        for task in plan.tasks:
            for seed in plan.seeds:
                record, ref = cell(probe, task, seed), cell(reference, task, seed)
                shown = ", ".join([_changes_text(probe.changes)] * bool(probe.changes)
                                  + [f"`{key}` unset" for key in probe.removed])
                head = f"| {probe.name} | {shown or '-'} | {task} | {seed} |"
                if record is None:
                    lines.append(f"{head} not run | | |")
                    continue
                lo, hi = _interval(record)
                success = f"{record['evaluation']['success_rate']:.2f} [{lo:.2f}, {hi:.2f}]"
                if (stale := old_core(record)) is not None:  # trained on numerics that differ from the other probes'
                    lines.append(f"{head} {success} on RL core {stale}, not compared (`bench probe` runs it again) | | |")
                    continue
                if found := cell_divergence(record):
                    success = f"{success} †"
                    diverged.add(probe.name)
                    health.append(f"- † {probe.name}, {task} seed {seed}: {found}")
                elif found := cell_overestimation(record):
                    success = f"{success} °"
                    health.append(f"- ° {probe.name}, {task} seed {seed}: {found}")
                verdict = ""
                if ref is not None and old_core(ref) is None and probe is not reference:
                    rlo, rhi = _interval(ref)
                    verdict = "**better**" if lo > rhi else "**worse**" if hi < rlo else "="
                verdicts.setdefault(probe.name, []).append(verdict)
                curve = " ".join(f"{p['success_rate']:.2f}" for p in record["curve"])
                lines.append(f"{head} {success} | {verdict} | {curve} |")
    if health:
        lines += ["", "## Critic health", "", *health]
    winners = [p for p in plan.probes if "**better**" in verdicts.get(p.name, []) and "**worse**" not in verdicts[p.name]
               and p.name not in diverged]
    if plan.confirm_seeds:
        lines += ["", f"## Confirmation on seeds {', '.join(map(str, plan.confirm_seeds))}", ""]
        if not winners:
            lines.append("No probe is a winner yet (an interval above the reference's on a task, below it on none).")
        for probe in winners:
            lines.append(f"- **{probe.name}**: {_confirmation(probe, reference, plan, cell)}")
    lines += ["", "## Why each probe", ""]
    lines += [f"- **{p.name}**: {p.why}" for p in plan.probes]
    return "\n".join(lines) + "\n"
