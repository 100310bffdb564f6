"""``make demo``: the main job end to end on the embedded ``smoke`` suite.

Converts the suite's scripted demonstrations, trains and evaluates the reference submissions (scripted expert,
random, behaviour cloning) on it, and prints the leaderboard table. Results go to a temporary directory, so
the committed leaderboard is untouched.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from ifobench.cli import main as cli
from ifobench.harness.results import REPO_ROOT

SUBMISSIONS = ("expert", "random", "bc")


def main() -> int:
    work = Path(tempfile.mkdtemp(prefix="ifobench-demo-"))
    demos = work / "reach-demos"
    print(f"== 1/3 converting 5 scripted reach-v3 demonstrations into {demos}")
    steps = [
        ["datasets", "convert", "scripted", "--tasks", "reach-v3", "--episodes", "5", "--out", str(demos)],
        ["datasets", "verify", str(demos)],
    ]
    for name in SUBMISSIONS:
        steps.append(["bench", "run", str(REPO_ROOT / "baselines" / name), "--suite", "smoke",
                      "--results", str(work / "results"), "--cache", str(work / "cache")])
    steps.append(["leaderboard", "build", "--results", str(work / "results"), "--out", str(work / "LEADERBOARD.md")])
    for i, argv in enumerate(steps):
        if i == 2:
            print(f"== 2/3 running {', '.join(SUBMISSIONS)} on the smoke suite")
        code = cli(argv)
        if code:
            return code
    print("== 3/3 leaderboard\n")
    print((work / "LEADERBOARD.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
