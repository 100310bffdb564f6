"""The fixed protocol: budgets, hidden rewards, the ifo track without actions, determinism, resume, bad input."""

from __future__ import annotations

import json
import math
import os
import platform
import re
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest

from _checks import METHODS, kill_cli_when, wrong_permissions
from _checks import grid_suite_file as _suite
from _checks import walker_submission as _submission
from ifobench.cli import main
from ifobench.data import DatasetError
from ifobench.harness.errors import BudgetExceeded, ProtocolError
from ifobench.harness.evaluate import PolicyRef, evaluate
from ifobench.harness.results import CodeSnapshot, code_sha256, run_provenance
from ifobench.harness.runner import cell_lock_file, file_lock, run_cell, run_grid, save_policy, thinned
from ifobench.harness.submission import load_submission
from ifobench.harness.suite import load_suite

REPO = Path(__file__).resolve().parents[1]

HUNTER = METHODS + '''
import pyarrow.parquet as pq


class Hunter:
    """Opens the folder its demonstrations were given in and looks for any dataset there with an action column."""
    def train(self, demos, make_env, budget, seed, log):
        found = [str(f) for f in demos.root.parent.rglob("*.parquet") if "action" in pq.read_schema(f).names]
        log(found=len(found))
        return Policy()
'''


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("demo-cache")


def test_training_env_hides_reward_and_counts_steps(tmp_path, cache):
    sub = load_submission(_submission(tmp_path / "walker", steps=600))
    record = run_cell(sub, load_suite(_suite(tmp_path)), "reach-v3", 0, results_dir=tmp_path / "res", cache=cache)
    assert record["env_steps"] == 600
    assert record["train_metrics"][-1]["max_reward"] == 0.0 and not record["train_metrics"][-1]["any_info"]
    assert [p["env_steps"] for p in record["curve"]] == [300, 600]
    assert len(record["evaluation"]["episodes"]) == 3
    assert (tmp_path / "res/tiny/walker/reach-v3/seed-0.policy/policy.json").is_file()


def test_training_metrics_are_thinned_over_the_whole_run():
    records = [{"env_steps": 100 * i} for i in range(1, 1001)]
    kept = thinned(records, limit=200)
    assert len(kept) == 200 and kept[-1] == records[-1]
    assert {b["env_steps"] - a["env_steps"] for a, b in zip(kept, kept[1:])} == {500}
    assert thinned(records[:150], limit=200) == records[:150]


def test_provenance_names_the_cpu_so_wall_clock_can_be_compared():
    machine = run_provenance()["machine"]
    assert machine.startswith(platform.machine()) and machine.endswith(f", {os.cpu_count()} CPUs")
    if Path("/proc/cpuinfo").is_file():
        assert len(machine) > len(f"{platform.machine()}, {os.cpu_count()} CPUs")


def test_provenance_records_the_code_the_process_loaded_not_a_later_commit(tmp_path):
    def git(*args: str) -> None:
        subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=tmp_path, check=True,
                       capture_output=True)

    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "core.py").write_text("SCALE = 1\n")
    git("init", "-q")
    git("add", "src")
    git("commit", "-qm", "core")
    loaded = CodeSnapshot.take(tmp_path)
    assert loaded.provenance() == {"git_commit": loaded.git_commit, "git_dirty": False,
                                   "code_sha256": code_sha256(tmp_path), "code_changed_since_start": False}
    (tmp_path / "src" / "core.py").write_text("SCALE = 2\n")  # the tree changes under a running process
    git("commit", "-qam", "a later commit")
    later = loaded.provenance()
    assert later["git_commit"] == loaded.git_commit != CodeSnapshot.take(tmp_path).git_commit
    assert later["git_dirty"] and later["code_changed_since_start"]
    (tmp_path / "src" / "core.py").write_text("SCALE = 1\n")
    assert not loaded.provenance()["git_dirty"]


def test_stepping_past_the_budget_fails(tmp_path, cache):
    sub = load_submission(_submission(tmp_path / "greedy", steps=601))
    with pytest.raises(BudgetExceeded, match="budget of 600"):
        run_cell(sub, load_suite(_suite(tmp_path)), "reach-v3", 0, results_dir=tmp_path / "res", cache=cache)
    assert not (tmp_path / "res/tiny/greedy/reach-v3/seed-0.json").exists()


def test_ifo_submission_gets_no_actions(tmp_path, cache):
    sub = load_submission(_submission(tmp_path / "peeker", want_actions=True))
    with pytest.raises(DatasetError, match="no 'action' column"):
        run_cell(sub, load_suite(_suite(tmp_path)), "reach-v3", 0, results_dir=tmp_path / "res", cache=cache)
    oracle = load_submission(_submission(tmp_path / "oracle", track="oracle", want_actions=True))
    run_cell(oracle, load_suite(_suite(tmp_path)), "reach-v3", 0, results_dir=tmp_path / "res", cache=cache)


def test_an_ifo_cell_finds_no_dataset_with_actions_where_its_demos_are(tmp_path, cache):
    suite = load_suite(_suite(tmp_path))
    oracle = load_submission(_submission(tmp_path / "oracle", track="oracle"))
    run_cell(oracle, suite, "reach-v3", 0, results_dir=tmp_path / "res", cache=cache)  # fills the oracle cache
    folder = _submission(tmp_path / "hunter")
    (folder / "methods.py").write_text(HUNTER)
    toml = folder / "submission.toml"
    toml.write_text(toml.read_text().replace("methods:Walker", "methods:Hunter"))
    record = run_cell(load_submission(folder), suite, "reach-v3", 0, results_dir=tmp_path / "res", cache=cache)
    assert record["train_metrics"][-1]["found"] == 0
    assert list((cache / "oracle").glob("reach-v3-*")) and list((cache / "ifo").glob("reach-v3-*"))


def test_evaluation_is_deterministic_across_runs_and_workers(tmp_path):
    sub = load_submission(REPO / "baselines" / "random")
    policy = sub.make_method().train(None, None, 0, 3, None)
    ref = save_policy(policy, tmp_path / "policy", sub)
    goals = list(range(20))
    first = evaluate(ref, "reach-v3", 2027, goals, workers=1)
    again = evaluate(ref, "reach-v3", 2027, goals, workers=1)
    parallel = evaluate(ref, "reach-v3", 2027, goals, workers=2)
    assert first == again == parallel
    assert len({e.episode_return for e in first}) > 1


@pytest.mark.parametrize("out, message", [("shape", r"returned shape \(3, 3\), expected \(3, 4\)"), ("nan", "NaN")])
def test_bad_policy_output_names_the_submission(tmp_path, cache, out, message):
    sub = load_submission(_submission(tmp_path / f"bad-{out}", out=out))
    with pytest.raises(ProtocolError, match=rf"submission 'bad-{out}': field 'act': .*{message}"):
        run_cell(sub, load_suite(_suite(tmp_path)), "reach-v3", 0, results_dir=tmp_path / "res", cache=cache)


def test_malformed_submissions_and_suites(tmp_path, capsys):
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "submission.toml").write_text('name = "broken"\ntrack = "ifo"\nentry_point = "nowhere:Nothing"\npaper = "x"\n')
    not_toml = _submission(tmp_path / "not-toml")
    (not_toml / "submission.toml").write_text("name = [unclosed")
    bad_track = _submission(tmp_path / "bad-track")
    (bad_track / "submission.toml").write_text(
        (bad_track / "submission.toml").read_text().replace('track = "ifo"', 'track = "cheating"')
    )
    cases = [
        (["bench", "run", str(broken), "--suite", "smoke"], "field 'entry_point'"),
        (["bench", "run", str(not_toml), "--suite", "smoke"], "not valid TOML"),
        (["bench", "run", str(bad_track), "--suite", "smoke"], "field 'track' must be one of"),
        (["bench", "run", str(REPO / "baselines/random"), "--suite", "nonesuch"], "unknown suite 'nonesuch'"),
    ]
    for argv, message in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
    bad_suite = _suite(tmp_path)
    bad_suite.write_text(bad_suite.read_text().replace("goal_seed = 2027", "goal_seed = 0"))
    with pytest.raises(ProtocolError, match="field 'demos.seed' must differ"):
        load_suite(bad_suite)


def test_killed_grid_resumes_without_losing_or_duplicating(tmp_path, cache):
    submission = _submission(tmp_path / "walker", steps=600)
    suite = _suite(tmp_path)
    results = tmp_path / "res"
    first_cell = results / "tiny/walker/reach-v3/seed-0.json"
    kill_cli_when(["bench", "run", str(submission), "--suite", str(suite), "--results", str(results),
                   "--cache", str(cache)], first_cell.exists)
    done_before = {p: p.read_bytes() for p in results.rglob("seed-*.json")}
    assert first_cell in done_before and len(done_before) < 4
    records = run_grid(submission, str(suite), results_dir=results, cache=cache, progress=False)
    assert len(records) == 4 - len(done_before)
    after = sorted(results.rglob("seed-*.json"))
    assert len(after) == 4
    assert all(p.read_bytes() == b for p, b in done_before.items())
    assert not list(results.rglob("*.partial*")) and not list(results.rglob(".*.lock"))
    assert wrong_permissions(results) == {}
    cells = {(json.loads(p.read_text())["task"], json.loads(p.read_text())["seed"]) for p in after}
    assert cells == {(t, s) for t in ("reach-v3", "drawer-close-v3") for s in (0, 1)}


def test_a_result_made_with_other_hyperparameters_is_run_again(tmp_path, cache, capsys):
    submission, suite, results = _submission(tmp_path / "walker", steps=10), _suite(tmp_path), tmp_path / "res"
    grid = {"seeds": [0], "tasks": ["reach-v3"], "results_dir": results, "cache": cache, "progress": False}
    assert len(run_grid(submission, str(suite), **grid)) == 1
    assert run_grid(submission, str(suite), **grid) == []
    toml = submission / "submission.toml"
    toml.write_text(toml.read_text().replace("steps = 10", "steps = 20"))
    main(["bench", "status", str(submission), "--suite", str(suite), "--results", str(results)])
    assert "stale result" in capsys.readouterr().out
    (rerun,) = run_grid(submission, str(suite), **grid)
    assert rerun["submission"]["hyperparameters"] == {"steps": 20}
    assert run_grid(submission, str(suite), **grid) == []


def test_a_cell_held_by_another_process_is_skipped(tmp_path, cache, capsys):
    submission, suite, results = _submission(tmp_path / "walker", steps=10), _suite(tmp_path), tmp_path / "res"
    grid = {"seeds": [0, 1], "tasks": ["reach-v3"], "results_dir": results, "cache": cache, "progress": False}
    held = results / "tiny/walker/reach-v3/seed-0.json"
    with file_lock(cell_lock_file(held), wait=False) as mine:  # as another `bench run` would hold it
        assert mine
        assert [r["seed"] for r in run_grid(submission, str(suite), **grid)] == [1]
        main(["bench", "status", str(submission), "--suite", str(suite), "--results", str(results)])
        assert "seed 0: running, to run" in capsys.readouterr().out
    assert [r["seed"] for r in run_grid(submission, str(suite), **grid)] == [0]


def test_several_submissions_run_breadth_first(tmp_path, cache):
    first, second = _submission(tmp_path / "first"), _submission(tmp_path / "second")
    records = run_grid([first, second], str(_suite(tmp_path)), seeds=[1], results_dir=tmp_path / "res", cache=cache,
                       progress=False)
    order = [(r["submission"]["name"], r["task"], r["seed"]) for r in records]
    assert order == [("first", "reach-v3", 1), ("second", "reach-v3", 1),
                     ("first", "drawer-close-v3", 1), ("second", "drawer-close-v3", 1)]


def test_leaderboard_verify_reproduces_and_catches_a_changed_result(tmp_path, cache):
    from ifobench.harness.reproduce import reproduce

    sub = load_submission(REPO / "baselines" / "random")
    run_cell(sub, load_suite("smoke"), "reach-v3", 4, results_dir=tmp_path, cache=cache)
    path = tmp_path / "smoke/random/reach-v3/seed-4.json"
    assert reproduce(path).reproduced
    retrained = reproduce(path, retrain=True, tolerance=0.0)
    assert retrained.reproduced and "reproduces exactly" in retrained.summary
    record = json.loads(path.read_text())
    evaluation = record["evaluation"]
    evaluation["episodes"][0]["episode_return"] += 10.0
    evaluation["mean_return"] += 10.0 / len(evaluation["episodes"])  # edited consistently
    path.write_text(json.dumps(record))
    changed = reproduce(path)
    assert not changed.reproduced and "DOES NOT reproduce" in changed.summary
    evaluation["episodes"][0]["episode_return"] -= 10.0
    evaluation["mean_return"] -= 10.0 / len(evaluation["episodes"])
    evaluation["episodes"][0]["expert_w1_m"] += 0.01  # the distance is compared too
    evaluation["expert_w1_m"] = float(np.mean([e["expert_w1_m"] for e in evaluation["episodes"]]))
    path.write_text(json.dumps(record))
    changed = reproduce(path)
    assert not changed.reproduced and "DOES NOT reproduce" in changed.summary
    record["submission"]["hyperparameters"] = {"other": 1}  # retraining would train another configuration
    path.write_text(json.dumps(record))
    with pytest.raises(ProtocolError, match="--retrain would train another configuration"):
        reproduce(path, retrain=True)


def test_a_return_one_ulp_apart_is_the_same_episode_a_changed_outcome_is_not():
    """Meta-World's reward sums float64 numpy/BLAS math whose last bits follow the CPU's SIMD kernels: a return
    1 ulp apart (as measured between an Intel Xeon and an AMD EPYC) reproduces; any other change does not."""
    from ifobench.harness.reproduce import _reproduces

    recorded = {"goal": 2, "success": False, "episode_return": 1709.7396724064229, "first_success_step": None}
    assert _reproduces({**recorded, "episode_return": math.nextafter(1709.7396724064229, 0.0)}, recorded)
    assert not _reproduces({**recorded, "episode_return": 1709.7396724064229 * (1 + 1e-6)}, recorded)
    assert not _reproduces({**recorded, "success": True, "first_success_step": 480}, recorded)


@pytest.mark.parametrize("field, value, message", [
    ("evaluation.success_rate", 1.0, "field 'evaluation.success_rate' is 1.0, but its episodes give 0.0"),
    ("evaluation.median_steps_to_success", 12.0, "field 'evaluation.median_steps_to_success' is 12.0"),
    ("curve", [{"env_steps": 1500, "success_rate": 0.4, "mean_return": 0.0, "median_steps_to_success": None}],
     "field 'curve': points at [1500] env steps, the suite measures at [1000, 2000]"),
    ("env_steps", 5000, "field 'env_steps' is 5000, outside 0..budget"),
    ("suite.hash", "0" * 16, "field 'suite.hash' is not the hash of the recorded suite 'config'"),
    ("submission.folder", "../../../elsewhere/sub", "field 'submission.folder' must be the name of a folder in"),
    ("checkpoint.policy_class", "subprocess:Popen", "field 'checkpoint.policy_class' must name a class of ifobench"),
    ("provenance.git_commit", "not-a-commit", "field 'provenance.git_commit' must be 40 hex digits"),
    ("suite", None, "a field is missing or of the wrong type"),
])
def test_verify_checks_every_number_a_result_shows_and_trusts_no_path_in_it(tmp_path, cache, capsys, field, value,
                                                                            message):
    from ifobench.leaderboard import load_cells

    sub = load_submission(REPO / "baselines" / "random")
    run_cell(sub, load_suite("smoke"), "reach-v3", 4, results_dir=tmp_path, cache=cache)
    path = tmp_path / "smoke/random/reach-v3/seed-4.json"
    record = json.loads(path.read_text())
    *parents, key = field.split(".")
    target = record
    for name in parents:
        target = target[name]
    if value is None:
        del target[key]
    else:
        target[key] = value
    path.write_text(json.dumps(record))
    assert main(["leaderboard", "verify", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err
    if field != "submission.folder":  # build reads no code; its own check of the folder name is in load_cell
        with pytest.raises(ValueError, match="field '"):
            load_cells(tmp_path)


def test_reevaluate_adds_the_distance_and_refuses_changed_episodes_and_a_changed_policy(tmp_path, cache, capsys):
    from ifobench.harness.reproduce import reproduce

    sub = load_submission(REPO / "baselines" / "random")
    run_cell(sub, load_suite("smoke"), "reach-v3", 4, results_dir=tmp_path, cache=cache)
    path = tmp_path / "smoke/random/reach-v3/seed-4.json"
    record = json.loads(path.read_text())
    distances = [e["expert_w1_m"] for e in record["evaluation"]["episodes"]]
    assert record["evaluation"]["expert_w1_m"] == pytest.approx(np.mean(distances)) and min(distances) > 0.05
    for episode in record["evaluation"]["episodes"]:  # as results made before the distance existed
        del episode["expert_w1_m"]
    del record["evaluation"]["expert_w1_m"]
    path.write_text(json.dumps(record))
    assert reproduce(path).reproduced  # an old result still verifies
    assert main(["leaderboard", "reevaluate", str(path)]) == 0
    assert "(0 of 10 episodes changed), W1 to the expert" in capsys.readouterr().out
    again = json.loads(path.read_text())
    assert [e["expert_w1_m"] for e in again["evaluation"]["episodes"]] == distances
    assert again["evaluation"]["provenance"]["git_commit"] == run_provenance()["git_commit"]
    true_return = again["evaluation"]["episodes"][0]["episode_return"]
    again["evaluation"]["episodes"][0]["episode_return"] += 1.0
    again["evaluation"]["mean_return"] += 1.0 / len(again["evaluation"]["episodes"])
    path.write_text(json.dumps(again))
    before = path.read_bytes()
    assert main(["leaderboard", "reevaluate", str(path)]) == 2
    assert f"{path}: 1 of 10 episodes do not reproduce the recorded ones; nothing written" in capsys.readouterr().err
    assert path.read_bytes() == before
    assert main(["leaderboard", "reevaluate", "--accept-changes", str(path)]) == 0
    assert "(1 of 10 episodes changed)" in capsys.readouterr().out
    assert json.loads(path.read_text())["evaluation"]["episodes"][0]["episode_return"] == true_return
    policy_file = next(path.with_suffix(".policy").iterdir())
    policy_file.write_bytes(policy_file.read_bytes() + b" ")
    before = path.read_bytes()
    for command in ("reevaluate", "verify"):
        assert main(["leaderboard", command, str(path)]) == 2
        assert f"{policy_file}: missing or not the policy this result recorded" in capsys.readouterr().err
    assert path.read_bytes() == before


def _privileged(folder: Path, track: str) -> Path:
    folder.mkdir(parents=True)
    (folder / "methods.py").write_text(METHODS)
    (folder / "submission.toml").write_text(
        f'name = "{folder.name}"\ntrack = "{track}"\nprivileges = ["dense_reward"]\nentry_point = "methods:Walker"\n'
        'paper = "test"\n\n[hyperparameters]\nsteps = 50\n'
    )
    return folder


@pytest.mark.parametrize("track", ["ifo", "oracle"])
def test_a_privileged_reward_is_refused_to_ifo_and_oracle_submissions(tmp_path, track):
    with pytest.raises(ProtocolError, match="field 'privileges': only a reference submission may be privileged"):
        load_submission(_privileged(tmp_path / "cheat", track))


def test_only_the_dense_reward_privilege_reveals_the_reward(tmp_path, cache):
    suite = load_suite(_suite(tmp_path))
    ceiling = load_submission(_privileged(tmp_path / "ceiling", "reference"))
    record = run_cell(ceiling, suite, "reach-v3", 0, results_dir=tmp_path / "res", cache=cache)
    assert record["train_metrics"][-1]["max_reward"] > 0 and not record["train_metrics"][-1]["any_info"]
    assert record["submission"]["privileges"] == ["dense_reward"]
    plain = load_submission(_submission(tmp_path / "plain", track="reference", steps=50))
    record = run_cell(plain, suite, "reach-v3", 0, results_dir=tmp_path / "res", cache=cache)
    assert record["train_metrics"][-1]["max_reward"] == 0.0 and "privileges" not in record["submission"]


def test_validation_goals_are_their_own_grid_and_never_enter_the_leaderboard(tmp_path, cache, capsys):
    from ifobench.envs import MetaWorldTask
    from ifobench.leaderboard import load_cells

    suite_file = _suite(tmp_path)
    suite_file.write_text(suite_file.read_text() + "\n[validation]\ngoal_seed = 1\n")
    sub = _submission(tmp_path / "walker", steps=10)
    validation = tmp_path / "validation"
    run_grid(sub, str(suite_file), seeds=[0], tasks=["reach-v3"], results_dir=validation, cache=cache,
             progress=False, goals="validation")
    record = json.loads((validation / "tiny/walker/reach-v3/seed-0.json").read_text())
    assert record["evaluation"]["goal_seed"] == 1 and record["config"]["evaluation"]["goal_seed"] == 1
    def goals(seed: int) -> set[tuple[float, ...]]:
        env = MetaWorldTask("reach-v3", seed)
        return {tuple(env.reset(options={"goal": i})[0][36:39]) for i in range(50)}

    assert not goals(1) & goals(2027) and not goals(1) & goals(0)
    with pytest.raises(ValueError, match="a validation result never enters the leaderboard"):
        load_cells(validation)
    assert main(["bench", "run", str(sub), "--suite", str(suite_file), "--goals", "validation",
                 "--results", str(REPO / "leaderboard" / "results")]) == 2
    assert "validation results never go into the leaderboard's leaderboard/results" in capsys.readouterr().err


PROBES = """
submission = "{sub}"
suite = "{suite}"
tasks = ["reach-v3"]
seeds = [0]
confirm_seeds = [1]
reference = "base"

[[probe]]
name = "base"
why = "the submission as it is"

[[probe]]
name = "longer"
why = "twice the steps"
set = {{ steps = 20 }}
"""


def test_probes_run_each_variant_on_validation_goals_and_tabulate_them(tmp_path, cache, capsys):
    from ifobench.harness.probes import load_probes, probe_table
    from ifobench.harness.runner import grid_suite, run_submissions

    suite_file = _suite(tmp_path)
    suite_file.write_text(suite_file.read_text() + "\n[validation]\ngoal_seed = 1\n")
    sub = _submission(tmp_path / "walker", steps=10)
    probe_file = tmp_path / "walker-probes.toml"
    probe_file.write_text(PROBES.format(sub=sub, suite=suite_file))
    plan = load_probes(probe_file)
    validation = tmp_path / "validation"
    suite = grid_suite(plan.suite, "validation", validation)
    common = ["--results", str(validation), "--cache", str(cache)]
    assert main(["bench", "probe", str(probe_file), "--only", "longer", "--tasks", "reach-v3", *common]) == 0
    assert sorted(p.name for p in (validation / "tiny").iterdir()) == ["walker@longer"]
    assert main(["bench", "probe", str(probe_file), "--only", "longest", *common]) == 2
    assert f"{probe_file}: no probe named longest (it has base, longer on reach-v3)" in capsys.readouterr().err
    assert main(["bench", "probe", str(probe_file), *common]) == 0
    for name, steps in (("base", 10), ("longer", 20)):
        record = json.loads((validation / f"tiny/walker@{name}/reach-v3/seed-0.json").read_text())
        assert record["submission"]["hyperparameters"]["steps"] == steps and record["env_steps"] == steps
        assert record["evaluation"]["goal_seed"] == 1
    assert run_submissions([p.submission for p in plan.probes], suite, [0], ["reach-v3"], results_dir=validation,
                           cache=cache, progress=False) == []  # finished probes are not run again
    table = probe_table(plan, suite, validation)
    assert "| longer | `steps = 20` | reach-v3 | 0 | 0.00 [0.00, 0.56] | = |" in table
    assert "- **longer**: twice the steps" in table
    assert "No probe is a winner yet" in table
    stale = validation / "tiny/walker@longer/reach-v3/seed-0.json"
    record = json.loads(stale.read_text())
    record["submission"]["hyperparameters"]["steps"] = 30  # as a probe edited after it ran would leave it
    stale.write_text(json.dumps(record))
    with pytest.raises(ProtocolError, match="made with other hyperparameters than probe 'longer' sets now"):
        probe_table(plan, suite, validation)
    record["submission"]["hyperparameters"]["steps"] = 20
    stale.write_text(json.dumps(record))
    assert main(["bench", "probe", str(probe_file), "--confirm", "--only", "longer", *common]) == 0
    assert (validation / "tiny/walker@longer/reach-v3/seed-1.json").exists()
    assert not (validation / "tiny/walker@base/reach-v3/seed-1.json").exists()


def test_a_probe_that_wins_on_one_seed_is_adopted_only_if_its_mean_over_all_seeds_is_above_the_references():
    """Also decided early: once no result of the unrun confirmation cells could change the verdict."""
    from ifobench.harness.probes import Probe, ProbePlan, _confirmation

    probe, reference = (Probe(name, "why", {}, None) for name in ("sharper", "base"))
    plan = ProbePlan(Path("validation/probes/x.toml"), "cpu", ("reach-v3", "door-open-v3"), (0,), "base",
                     (reference, probe), (1, 2))
    rates = {("sharper", "reach-v3"): [0.6, 0.2, 0.3], ("base", "reach-v3"): [0.2, 0.4, 0.3],
             ("sharper", "door-open-v3"): [0.5, 0.5, 0.5], ("base", "door-open-v3"): [0.1, 0.2, 0.3]}

    def cell(who, task, seed, rates=rates):
        values = rates[who.name, task]
        return {"evaluation": {"success_rate": values[seed]}} if seed < len(values) else None

    assert _confirmation(probe, reference, plan, cell) == (
        "mean over seeds 0, 1, 2: reach-v3 0.37 against 0.30; door-open-v3 0.50 against 0.20. **adopted**")
    rates[("sharper", "reach-v3")] = [0.6, 0.1, 0.1]  # won on seed 0, lost on the mean
    assert _confirmation(probe, reference, plan, cell).endswith("reach-v3 0.27 against 0.30; door-open-v3 0.50 "
                                                                "against 0.20. not adopted")
    rates[("sharper", "door-open-v3")] = [0.5]  # reach's full means already rule it out
    assert _confirmation(probe, reference, plan, cell).endswith(
        "door-open-v3 0.50 against 0.20 (1 and 3 of 3 seeds). not adopted, decided with 2 cell(s) unrun: at success 1 "
        "for the probe and 0 for the reference they would not lift its mean above on every task")
    rates[("sharper", "reach-v3")] = [0.6, 0.2, 0.3]  # above on reach; door's two missing seeds could go either way
    assert _confirmation(probe, reference, plan, cell).endswith(
        "door-open-v3 0.50 against 0.20 (1 and 3 of 3 seeds). to confirm: "
        "`ifobench bench probe validation/probes/x.toml --confirm --only sharper base`")
    rates[("sharper", "door-open-v3")] = [0.9, 0.9]  # (0.9 + 0.9 + 0) / 3 = 0.6 > 0.2 whatever seed 2 scores
    assert _confirmation(probe, reference, plan, cell).endswith(
        "door-open-v3 0.90 against 0.20 (2 and 3 of 3 seeds). **adopted**, decided with 1 cell(s) unrun: at success 0 "
        "for the probe and 1 for the reference they would still leave its mean above on every task")
    rates[("base", "door-open-v3")] = [0.1, 0.2]  # the reference's missing seed at 1 would make it 1.3 / 3 = 0.43
    assert _confirmation(probe, reference, plan, cell).endswith("(2 and 2 of 3 seeds). **adopted**, decided with 2 "
                                                                "cell(s) unrun: at success 0 for the probe and 1 for "
                                                                "the reference they would still leave its mean above "
                                                                "on every task")
    rates[("base", "door-open-v3")] = [0.5, 0.6]  # 1.8 / 3 against at best 2.1 / 3: open
    assert _confirmation(probe, reference, plan, cell).endswith("(2 and 2 of 3 seeds). to confirm: `ifobench bench "
                                                                "probe validation/probes/x.toml --confirm --only "
                                                                "sharper base`")
    rates[("sharper", "door-open-v3")] = []  # the other task not run yet: nothing to average, seed 0 to run first
    assert _confirmation(probe, reference, plan, cell).endswith(
        "door-open-v3 not run. to run first: `ifobench bench probe validation/probes/x.toml --only sharper base`, "
        "then confirm")


@pytest.mark.parametrize("change,message", [
    ('reference = "base"', "field 'reference': no probe is named 'nobody'"),
    ('why = "twice the steps"', "probe 2 ('longer'): field 'why' must say why"),
    ("set = {{ steps = 20 }}", "probe 2 ('longer'): submission 'walker@longer': field 'hyperparameters': "),
])
def test_a_bad_probe_file_is_refused_before_anything_runs(tmp_path, change, message):
    from ifobench.harness.errors import ProtocolError
    from ifobench.harness.probes import load_probes

    broken = {'reference = "base"': 'reference = "nobody"', 'why = "twice the steps"': 'why = " "',
              "set = {{ steps = 20 }}": "set = {{ speed = 20 }}"}[change]
    probe_file = tmp_path / "probes.toml"
    probe_file.write_text(PROBES.replace(change, broken).format(sub=_submission(tmp_path / "walker"), suite="x"))
    with pytest.raises(ProtocolError, match=re.escape(message)):
        load_probes(probe_file)


def test_after_a_winner_is_adopted_the_reference_unsets_it_and_stays_what_was_probed(tmp_path):
    from ifobench.harness.errors import ProtocolError
    from ifobench.harness.probes import load_probes

    adopted = _submission(tmp_path / "walker", steps=20)  # the submission once "longer" was adopted into it
    probe_file = tmp_path / "probes.toml"
    probe_file.write_text(PROBES.replace('why = "the submission as it is"', 'unset = ["steps"]\nwhy = "as it was"')
                          .format(sub=adopted, suite="x"))
    base, longer = load_probes(probe_file).probes
    assert base.submission.hyperparameters == {} and base.removed == ("steps",)
    assert longer.submission.hyperparameters == {"steps": 20}
    probe_file.write_text(probe_file.read_text().replace('unset = ["steps"]', 'unset = ["speed"]'))
    with pytest.raises(ProtocolError, match=re.escape("probe 1 ('base'): field 'unset': the submission has no "
                                                      "hyperparameter 'speed'")):
        load_probes(probe_file)


def test_the_training_env_is_a_proxy_that_leads_nowhere_near_the_simulator(tmp_path):
    import gc
    import pickle

    from ifobench.envs import MetaWorldTask
    from ifobench.harness.training_env import TrainingEnvs

    envs = TrainingEnvs("reach-v3", goal_seed=0, budget=3, seed=7)
    try:
        env = envs.make_env()
        assert env.unwrapped is env and not hasattr(env, "env")
        with pytest.raises(TypeError, match="cannot be pickled"):
            pickle.dumps(env)
        seen, frontier = {id(env)}, [env]
        for _ in range(4):  # everything reachable from the proxy, four references deep
            frontier = [r for o in frontier for r in gc.get_referents(o) if id(r) not in seen and not seen.add(id(r))]
            assert not any(type(r).__module__.startswith("metaworld") or isinstance(r, MetaWorldTask) for r in frontier)
        with pytest.raises(ProtocolError, match="stepped after its episode ended .* call reset"):
            env.step(np.zeros(4))
        obs, info = env.reset()
        # the same goal and observations as an in-process MetaWorldTask on the same goal generator
        local = MetaWorldTask("reach-v3", 0)
        expected, _ = local.reset(options={"goal": int(np.random.default_rng([7 * 1000 + 1, 0]).integers(50))})
        assert np.array_equal(obs, expected) and info == {}
        for _ in range(3):
            obs, reward, terminated, truncated, info = env.step(np.full(4, 0.5))
            assert np.array_equal(obs, local.step(np.full(4, 0.5))[0]) and reward == 0.0 and info == {}
        assert envs.counter.used == 3
        env._call.__self__._steps.send(("step", 0, np.zeros(4)))  # a raw request past the proxy is counted too
        status, error = env._call.__self__._steps.recv()
        assert status == "error" and isinstance(error, BudgetExceeded)
    finally:
        envs.close()


def test_train_gets_a_log_without_the_curve_or_the_envs_and_the_server_keeps_the_step_count():
    """``train`` sees ``log(**metrics)``, ``log.checkpoint`` and ``log.checkpoints`` only: the harness's curve holds
    scores on the evaluation goals and its envs the budget. The env server's own count is what the harness records,
    and a closed server does not start again with a fresh budget."""
    from ifobench.harness.runner import MethodLog
    from ifobench.harness.training_env import TrainingEnvs

    class Inner:
        curve, envs, counter, checkpoints = ["evaluation scores"], "envs", "counter", "the checkpoint dir"
        metrics: list = []
        checkpointed: list = []

        def __call__(self, **metrics):
            self.metrics.append(metrics)

        def checkpoint(self, policy):
            self.checkpointed.append(policy)

    inner = Inner()
    log = MethodLog(inner)
    log(loss=1.0)
    log.checkpoint("policy")
    assert inner.metrics == [{"loss": 1.0}] and inner.checkpointed == ["policy"]
    assert log.checkpoints == "the checkpoint dir"
    for name in ("curve", "envs", "counter", "suite", "points"):
        assert not hasattr(log, name)
    with pytest.raises(AttributeError, match="read-only"):
        log.curve = []

    envs = TrainingEnvs("reach-v3", goal_seed=0, budget=3, seed=7)
    try:
        env = envs.make_env()
        env.reset()
        for _ in range(2):
            env.step(np.zeros(4))
        envs.counter.used = 0  # what a train() that reached the counter could write
    finally:
        envs.close()
    assert envs.counter.used == 2
    with pytest.raises(ProtocolError, match="the training envs were closed"):
        envs.make_env()


def test_a_probe_trained_on_an_older_rl_core_is_shown_but_not_compared():
    """ebm-ifo's milder-clip probe as committed at 1bd701d (frozen in tests/data/probe_results, so the test stands
    when `bench probe` replaces it) was trained on RL core 2, before its learned reward had its own random stream
    (core 3): the table shows its number and says it is not compared."""
    from ifobench.harness.probes import load_probes, probe_table
    from ifobench.harness.runner import grid_suite

    frozen = REPO / "tests/data/probe_results"
    plan = load_probes(REPO / "validation/probes/ebm-ifo.toml")
    table = probe_table(plan, grid_suite(plan.suite, "validation", frozen), frozen)
    row = next(line for line in table.splitlines() if line.startswith("| milder-clip |") and "reach-v3" in line)
    assert "0.00 [0.00, 0.07] on RL core 2, not compared (`bench probe` runs it again) | |" in row


def test_a_probe_whose_critic_diverged_is_marked_and_is_not_a_winner(tmp_path):
    """ebm-ifo's broader-noise probe on reach-v3 (frozen from 9d31e98) ends with its largest Q over twice what its
    rewards allow: the table marks it † and lists why. Were it far above the reference, it would still not be a
    winner to confirm. (Frozen on RL core 4: the copies here are restamped with the current core, as a probe that
    `bench probe` ran again would be, so that the table compares them.)"""
    import shutil

    from ifobench.harness.check import summary_of
    from ifobench.harness.health import RL_CORE_VERSION
    from ifobench.harness.probes import load_probes, probe_table
    from ifobench.harness.runner import grid_suite

    frozen = tmp_path / "probe_results"
    shutil.copytree(REPO / "tests/data/probe_results", frozen)
    for name in ("as-committed", "broader-noise"):
        path = frozen / f"cpu/ebm-ifo@{name}/reach-v3/seed-0.json"
        record = json.loads(path.read_text())
        record["provenance"]["rl_core"] = RL_CORE_VERSION
        path.write_text(json.dumps(record))
    plan = load_probes(REPO / "validation/probes/ebm-ifo.toml")
    suite = grid_suite(plan.suite, "validation", frozen)

    def row(table: str) -> str:
        return next(line for line in table.splitlines() if line.startswith("| broader-noise |") and "reach-v3" in line)

    table = probe_table(plan, suite, frozen)
    assert "| 0.10 [0.04, 0.21] † | = |" in row(table)
    assert "- † broader-noise, reach-v3 seed 0: Q max over 2x the bound the reward allows" in table
    path = frozen / "cpu/ebm-ifo@broader-noise/reach-v3/seed-0.json"
    record = json.loads(path.read_text())
    for episode in record["evaluation"]["episodes"]:
        episode["success"], episode["first_success_step"] = True, episode["first_success_step"] or 1
    record["evaluation"].update(summary_of(record["evaluation"]["episodes"]))
    path.write_text(json.dumps(record))
    table = probe_table(plan, suite, frozen)
    assert "| 1.00 [0.93, 1.00] † | **better** |" in row(table)
    assert "No probe is a winner yet" in table


def test_saved_policies_of_one_task_names_the_task_or_the_mix():
    from ifobench.harness.reproduce import saved_policies_of_one_task

    results = REPO / "leaderboard" / "results" / "cpu" / "bc"
    same = [results / "reach-v3" / "seed-0.json", results / "reach-v3" / "seed-1.json"]
    task, loaded = saved_policies_of_one_task(same)
    assert task == "reach-v3" and [record["seed"] for record, _ in loaded] == [0, 1]
    with pytest.raises(ProtocolError, match=r"one task, not \['push-v3', 'reach-v3'\]"):
        saved_policies_of_one_task(same + [results / "push-v3" / "seed-0.json"])
