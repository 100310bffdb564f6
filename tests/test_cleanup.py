"""Nothing is left behind: a killed conversion or grid, a failed cell and a refused download leave no temporary
once a later run has passed; a temporary of a process still running is never touched."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from _checks import kill_cli_when
from ifobench.cli import main
from ifobench.data.atomic import remove_stale_temporaries
from ifobench.harness.errors import ProtocolError

REPO = Path(__file__).resolve().parents[1]


def _leftovers(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob(".*") if ".partial" in p.name or p.name.endswith((".lock", ".download", ".tmp")))


@pytest.mark.parametrize("moment", ["started", "writing"])
def test_a_killed_conversion_is_cleaned_up_by_the_next_run(tmp_path, moment):
    out = tmp_path / "ds"
    argv = ["datasets", "convert", "scripted", "--tasks", "reach-v3", "--episodes", "3", "--out", str(out)]

    def ready() -> bool:
        partial = list(tmp_path.glob(".ds.partial-*"))
        return bool(partial) and (moment == "started" or any(partial[0].rglob("*.parquet")))

    kill_cli_when(argv, ready)
    assert list(tmp_path.glob(".ds.partial-*")) and not out.exists()
    assert main(argv) == 0
    assert out.is_dir() and _leftovers(tmp_path) == []


def test_only_temporaries_of_dead_processes_are_removed(tmp_path):
    out = tmp_path / "ds"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    mine = tmp_path / f".ds.partial-{os.getpid()}-abc"
    gone = tmp_path / f".ds.partial-{int(dead.stdout)}-def"
    other = tmp_path / f".other.partial-{int(dead.stdout)}-ghi"
    for folder in (mine, gone, other):
        folder.mkdir()
    remove_stale_temporaries(out)
    assert mine.is_dir() and not gone.exists() and other.is_dir()


FAILING = '''
class Boom:
    def train(self, demos, make_env, budget, seed, log):
        env = make_env()
        env.reset()
        env.step([0.0, 0.0, 0.0, 0.0])
        log.checkpoints.save(lambda d: (d / "x.json").write_text("{}"))
        raise RuntimeError("the discriminator exploded")
'''


def test_a_failing_train_gets_one_line_naming_the_submission_and_leaves_nothing(tmp_path, capsys):
    folder = tmp_path / "boom"
    folder.mkdir()
    (folder / "boom.py").write_text(textwrap.dedent(FAILING))
    (folder / "submission.toml").write_text('name = "boom"\ntrack = "ifo"\nentry_point = "boom:Boom"\npaper = "x"\n')
    results = tmp_path / "results"
    argv = ["bench", "run", str(folder), "--suite", "smoke", "--results", str(results), "--cache", str(tmp_path / "c")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "ifobench: error: submission 'boom': train() raised RuntimeError: the discriminator exploded"
    assert not any("Traceback" in line for line in err)
    assert _leftovers(results) == [] and not list(results.rglob("seed-*.json"))
    with pytest.raises(ProtocolError) as raised:  # --debug: the traceback, down to the submission's own error
        main(["--debug", *argv])
    assert isinstance(raised.value.__cause__, RuntimeError)
