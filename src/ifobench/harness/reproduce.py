"""``leaderboard verify``: re-run one result cell from its recorded config and seed.

Re-evaluating the saved policy (its files checked against their recorded sha256) must reproduce every episode's
outcome exactly and, where the result records it, its distance to the expert's states to float precision (the W1
solver's and numpy's sums are not promised bit for bit across CPUs; the states are). Retraining (``--retrain``)
runs the cell again from scratch into a temporary directory and must land within ``tolerance`` of the recorded
success rate (training on CPU is deterministic for most methods, but not promised across machines or thread
counts).

``leaderboard reevaluate`` replaces a result's evaluation by a new one of the same saved policy on the same goals,
recording the code and machine that made it: to add what the harness measures now (the distance to the expert's
states) to a result made before, which it refuses to write unless every episode reproduces; and, with
``accept_changes``, for when the harness's evaluation itself changes but the trained policies do not.
"""

from __future__ import annotations

import json
import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from ifobench.data.atomic import write_json_atomic
from ifobench.data.provenance import sha256_file
from ifobench.harness.evaluate import PolicyRef, evaluate, summarise
from ifobench.harness.check import DISTANCE, check_result, policy_class, submission_folder
from ifobench.harness.errors import ProtocolError
from ifobench.harness.health import RL_CORE_VERSION, old_core
from ifobench.harness.results import REPO_ROOT, SCHEMA, made_with, run_provenance
from ifobench.harness.submission import Submission, load_submission
from ifobench.harness.suite import Suite, cell_config, load_suite


BASELINES = REPO_ROOT / "baselines"
OUTCOME = ("goal", "success", "first_success_step")
"""what an episode must reproduce exactly"""
RETURN_TOLERANCE = 1e-9
"""relative tolerance on a reproduced episode return: Meta-World's reward is float64 numpy/BLAS math whose last
bits depend on the CPU's SIMD kernels (ebm-ifo reach-v3 seed 0, evaluated on an Intel Xeon with AVX-512 and again
on an AMD EPYC: 7 of 50 returns 1 ulp apart, 1.2e-16 to 2.6e-16 relative, every success and first success equal)"""
DISTANCE_TOLERANCE = 1e-9
"""relative tolerance on a reproduced distance to the expert"""


@dataclass
class Reproduction:
    reproduced: bool
    summary: str


def load_checked_result(path: Path) -> dict:
    """The result at ``path``, checked for consistency (``harness.check``) before anything of it is used."""
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ProtocolError(f"{path}: cannot read result ({e})") from None
    if not isinstance(record, dict) or record.get("schema") != SCHEMA:
        raise ProtocolError(f"{path}: field 'schema' is not {SCHEMA}")
    check_result(record, path)
    return record


def _suite_of(record: dict, path: Path) -> Suite:
    suite = load_suite(record["suite"]["name"])
    if cell_config(record["config"], record["task"]) != suite.cell_config(record["task"]):
        raise ProtocolError(f"{path}: suite '{suite.name}' changed its demos, budget or evaluation since this result")
    return suite


def _cell(record: dict, submission: Submission) -> str:
    return f"{submission.name} / {record['task']} / seed {record['seed']}"


def checked_policy(record: dict, path: Path) -> Path:
    """The saved policy folder of the result at ``path``, its files checked against their recorded sha256."""
    policy = path.with_suffix(".policy")
    for name, digest in record["checkpoint"]["files"].items():
        if not (policy / name).is_file() or sha256_file(policy / name) != digest:
            raise ProtocolError(f"{policy / name}: missing or not the policy this result recorded (sha256 differs)")
    return policy


def saved_policy(path: Path, baselines: Path = BASELINES) -> tuple[dict, PolicyRef]:
    """The result at ``path`` (checked for consistency) and a ``PolicyRef`` to its checked saved policy."""
    record = load_checked_result(path)
    policy = checked_policy(record, path)
    module, qualname = policy_class(record, path)
    return record, PolicyRef(module, qualname, str(policy), str(submission_folder(record, path, baselines)))


def saved_policies_of_one_task(paths: list[Path]) -> tuple[str, list[tuple[dict, PolicyRef]]]:
    """``saved_policy`` of each result at ``paths``, and the one task they share (analyses that compare policies on
    one task's goals or demonstrations); a ``ProtocolError`` naming the tasks if there are several."""
    loaded = [saved_policy(path) for path in paths]
    tasks = sorted({record["task"] for record, _ in loaded})
    if len(tasks) != 1:
        raise ProtocolError(f"give results of one task, not {tasks}")
    return tasks[0], loaded


def _evaluate_saved_policy(record: dict, path: Path, submission: Submission, workers: int) -> dict:
    """The summary of a new evaluation of the cell's saved policy (``checked_policy``) on its recorded goals."""
    policy = checked_policy(record, path)
    recorded = record["evaluation"]
    module, qualname = policy_class(record, path)
    ref = PolicyRef(module, qualname, str(policy), str(submission.folder))
    goals = [e["goal"] for e in recorded["episodes"]]
    return summarise(evaluate(ref, record["task"], recorded["goal_seed"], goals, workers, f"submission '{submission.name}'"))


def _reproduces(again: dict, recorded: dict) -> bool:
    """Whether a new episode reproduces a recorded one: its outcome exactly, its return to ``RETURN_TOLERANCE``,
    its distance to the expert (where recorded) to ``DISTANCE_TOLERANCE``."""
    if any(again[k] != recorded[k] for k in OUTCOME):
        return False
    if not math.isclose(again["episode_return"], recorded["episode_return"], rel_tol=RETURN_TOLERANCE, abs_tol=1e-12):
        return False
    return DISTANCE not in recorded or math.isclose(again[DISTANCE], recorded[DISTANCE], rel_tol=DISTANCE_TOLERANCE,
                                                    abs_tol=1e-12)


def _changed(again: dict, recorded: dict) -> int:
    """How many of the recorded evaluation's episodes the new one does not reproduce."""
    return sum(not _reproduces(a, r) for a, r in zip(again["episodes"], recorded["episodes"], strict=True))


def _distance(evaluation: dict) -> str:
    return f"{100 * evaluation[DISTANCE]:.2f} cm" if DISTANCE in evaluation else "none"


def reproduce(result: str | Path, retrain: bool = False, tolerance: float = 0.1, workers: int = 1,
              baselines: Path = BASELINES) -> Reproduction:
    """Re-evaluate (or retrain) the cell of ``result`` with the submission named in it, looked up in ``baselines``;
    it reproduces when every episode comes out the same (``_reproduces``; the summary numbers follow from them)."""
    path = Path(result)
    record = load_checked_result(path)
    suite = _suite_of(record, path)
    submission = load_submission(submission_folder(record, path, Path(baselines)))
    recorded = record["evaluation"]
    cell = _cell(record, submission)
    if not retrain:
        again = _evaluate_saved_policy(record, path, submission, workers)
        same = _changed(again, recorded) == 0
        verdict = "reproduces exactly" if same else "DOES NOT reproduce"
        return Reproduction(same, f"{cell}: re-evaluated saved policy on {len(again['episodes'])} goals: success "
                                  f"{again['success_rate']:.3f} vs recorded {recorded['success_rate']:.3f}, W1 to the "
                                  f"expert {_distance(again)} vs recorded {_distance(recorded)}; {verdict}")
    version = old_core(record)
    if version is not None:
        raise ProtocolError(f"{path}: trained on RL core {version}, this code has core {RL_CORE_VERSION}; retrain it at "
                            f"its commit {record['provenance'].get('git_commit')} (verify without --retrain still "
                            "checks its policy)")
    if not made_with(record["submission"], submission.entry_point, submission.hyperparameters):
        raise ProtocolError(f"{path}: made with another entry point or other hyperparameters than "
                            f"{submission.folder / 'submission.toml'} has now; --retrain would train another "
                            "configuration (verify without --retrain still checks its policy)")
    from ifobench.harness.runner import run_cell

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        again = run_cell(submission, suite, record["task"], record["seed"], workers,
                         results_dir=tmp / "results")["evaluation"]
    diff = abs(again["success_rate"] - recorded["success_rate"])
    ok = diff <= tolerance
    exact = _changed(again, recorded) == 0
    verdict = "reproduces exactly" if exact else ("reproduces within tolerance" if ok else "DOES NOT reproduce")
    return Reproduction(ok, f"{cell}: retrained: success {again['success_rate']:.3f} vs recorded "
                            f"{recorded['success_rate']:.3f} (|diff| {diff:.3f}, tolerance {tolerance}); {verdict}")


def reevaluate(result: str | Path, workers: int = 1, baselines: Path = BASELINES, accept_changes: bool = False) -> str:
    """Evaluate the cell's saved policy again and write that evaluation, with its provenance, into the result;
    refused when an episode does not reproduce, unless ``accept_changes``."""
    path = Path(result)
    record = load_checked_result(path)
    _suite_of(record, path)
    submission = load_submission(submission_folder(record, path, Path(baselines)))
    recorded = record["evaluation"]
    start = time.perf_counter()
    again = _evaluate_saved_policy(record, path, submission, workers)
    changed, n = _changed(again, recorded), len(again["episodes"])
    if changed and not accept_changes:
        raise ProtocolError(f"{path}: {changed} of {n} episodes do not reproduce the recorded ones; nothing written "
                            "(--accept-changes writes them, for when the harness's evaluation itself changed)")
    record["wall_time_s"]["eval"] = round(time.perf_counter() - start, 2)
    record["evaluation"] = {"goal_seed": recorded["goal_seed"], "horizon": recorded["horizon"], **again,
                            "provenance": run_provenance()}
    write_json_atomic(path, record)
    return (f"{_cell(record, submission)}: success {recorded['success_rate']:.3f} -> {again['success_rate']:.3f} "
            f"({changed} of {n} episodes changed), W1 to the expert {_distance(again)}")
