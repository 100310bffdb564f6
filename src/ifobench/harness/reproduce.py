"""``leaderboard verify``: re-run one result cell from its recorded config and seed.

Re-evaluating the saved policy (its files checked against their recorded sha256) must reproduce every episode
exactly. Retraining (``--retrain``) runs the cell again from scratch into a temporary directory and must land
within ``tolerance`` of the recorded success rate (training on CPU is deterministic for most methods, but not
promised across machines or thread counts).

``leaderboard reevaluate`` replaces a result's evaluation by a new one of the same saved policy on the same goals,
recording the code and machine that made it: for when the harness's evaluation changes but the trained policies
do not.
"""

from __future__ import annotations

import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from ifobench.data.atomic import write_json_atomic
from ifobench.data.provenance import sha256_file
from ifobench.harness.evaluate import PolicyRef, evaluate, summarise
from ifobench.harness.check import check_result, policy_class, submission_folder
from ifobench.harness.errors import ProtocolError
from ifobench.harness.health import RL_CORE_VERSION, old_core
from ifobench.harness.results import REPO_ROOT, SCHEMA, run_provenance
from ifobench.harness.submission import Submission, load_submission
from ifobench.harness.suite import Suite, cell_config, load_suite


BASELINES = REPO_ROOT / "baselines"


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


def _evaluate_saved_policy(record: dict, path: Path, submission: Submission, workers: int) -> dict:
    """The summary of a new evaluation of the cell's saved policy (its files checked against their recorded
    sha256) on its recorded goals."""
    for name, digest in record["checkpoint"]["files"].items():
        file = path.with_suffix(".policy") / name
        if not file.is_file() or sha256_file(file) != digest:
            raise ProtocolError(f"{file}: missing or not the policy this result recorded (sha256 differs)")
    recorded = record["evaluation"]
    module, qualname = policy_class(record, path)
    ref = PolicyRef(module, qualname, str(path.with_suffix(".policy")), str(submission.folder))
    goals = [e["goal"] for e in recorded["episodes"]]
    return summarise(evaluate(ref, record["task"], recorded["goal_seed"], goals, workers, f"submission '{submission.name}'"))


def reproduce(result: str | Path, retrain: bool = False, tolerance: float = 0.1, workers: int = 1,
              baselines: Path = BASELINES) -> Reproduction:
    """Re-evaluate (or retrain) the cell of ``result`` with the submission named in it, looked up in ``baselines``;
    it reproduces when every episode and every summary number the result shows come out the same."""
    path = Path(result)
    record = load_checked_result(path)
    suite = _suite_of(record, path)
    submission = load_submission(submission_folder(record, path, Path(baselines)))
    recorded = record["evaluation"]
    cell = _cell(record, submission)
    if not retrain:
        again = _evaluate_saved_policy(record, path, submission, workers)
        same = all(again[k] == recorded[k] for k in again)
        verdict = "reproduces exactly" if same else "DOES NOT reproduce"
        return Reproduction(same, f"{cell}: re-evaluated saved policy on {len(again['episodes'])} goals: success "
                                  f"{again['success_rate']:.3f} vs recorded {recorded['success_rate']:.3f}; {verdict}")
    version = old_core(record)
    if version is not None:
        raise ProtocolError(f"{path}: trained on RL core {version}, this code has core {RL_CORE_VERSION}; retrain it at "
                            f"its commit {record['provenance'].get('git_commit')} (verify without --retrain still "
                            "checks its policy)")
    from ifobench.harness.runner import run_cell

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        again = run_cell(submission, suite, record["task"], record["seed"], workers,
                         results_dir=tmp / "results")["evaluation"]
    diff = abs(again["success_rate"] - recorded["success_rate"])
    ok = diff <= tolerance
    exact = again["episodes"] == recorded["episodes"]
    verdict = "reproduces exactly" if exact else ("reproduces within tolerance" if ok else "DOES NOT reproduce")
    return Reproduction(ok, f"{cell}: retrained: success {again['success_rate']:.3f} vs recorded "
                            f"{recorded['success_rate']:.3f} (|diff| {diff:.3f}, tolerance {tolerance}); {verdict}")


def reevaluate(result: str | Path, workers: int = 1, baselines: Path = BASELINES) -> str:
    """Evaluate the cell's saved policy again and write that evaluation, with its provenance, into the result."""
    path = Path(result)
    record = load_checked_result(path)
    _suite_of(record, path)
    submission = load_submission(submission_folder(record, path, Path(baselines)))
    recorded = record["evaluation"]
    start = time.perf_counter()
    again = _evaluate_saved_policy(record, path, submission, workers)
    record["wall_time_s"]["eval"] = round(time.perf_counter() - start, 2)
    record["evaluation"] = {"goal_seed": recorded["goal_seed"], "horizon": recorded["horizon"], **again,
                            "provenance": run_provenance()}
    write_json_atomic(path, record)
    changed = sum(a != b for a, b in zip(again["episodes"], recorded["episodes"]))
    return (f"{_cell(record, submission)}: success {recorded['success_rate']:.3f} -> {again['success_rate']:.3f} "
            f"({changed} of {len(again['episodes'])} episodes changed)")
