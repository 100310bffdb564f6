"""``make demo``: the main job end to end on a small embedded default."""

from __future__ import annotations

import tempfile
from pathlib import Path

from ifobench.cli import main as cli


def main() -> int:
    out = Path(tempfile.mkdtemp(prefix="ifobench-demo-")) / "reach-5"
    print(f"== converting 5 scripted reach-v3 demonstrations into {out}")
    code = cli(["datasets", "convert", "scripted", "--tasks", "reach-v3", "--episodes", "5", "--out", str(out)])
    if code == 0:
        print("== verifying")
        code = cli(["datasets", "verify", str(out)])
    return code


if __name__ == "__main__":
    raise SystemExit(main())
