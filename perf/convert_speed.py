"""Conversion speed: video frames/s and MCAP messages/s, and where the time goes.

Builds its inputs like the tests do (markers rendered through a known camera; a JSON MCAP log), then times the
stages separately: video decoding, marker detection + pose, the whole conversion; MCAP decoding and the whole
conversion. Run: ``.venv/bin/python perf/convert_speed.py``.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import av  # noqa: E402

from ifobench.converters.mcap import McapConfig, convert_mcap, read_log  # noqa: E402
from ifobench.converters.video import MarkerTracker, VideoConfig, convert_video  # noqa: E402


def timed(label: str, count: int, unit: str, fn, repeats: int = 3) -> float:
    """Best of ``repeats`` runs (the machine is shared, so the minimum is the least disturbed)."""
    seconds = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        seconds = min(seconds, time.perf_counter() - start)
    print(f"{label:<40} {count:>6} {unit:<5} {seconds:7.3f} s  {count / seconds:9.0f} {unit}/s")
    return seconds


def main() -> None:
    import test_mcap
    import test_video

    work = Path(tempfile.mkdtemp(prefix="ifobench-perf-"))
    start = time.perf_counter()
    import lerobot.datasets.compute_stats  # noqa: F401  (the writer imports it once; keep it out of the rates)
    import lerobot.datasets.utils  # noqa: F401

    print(f"one-off import of lerobot's dataset modules: {time.perf_counter() - start:.1f} s (not counted below)")
    test_video.SECONDS = 6.0
    video = test_video.make_video(work / "demo.mp4")
    config = VideoConfig.load(test_video.write_config(work / "video.toml"))
    with av.open(str(video)) as c:
        frames = [f.to_ndarray(format="gray") for f in c.decode(video=0)]
    n = len(frames)
    print(f"video {video.stat().st_size / 1e3:.0f} kB, {n} frames of 160x120, 3 markers; MCAP: see below")
    decode = timed("video: decode (PyAV, grey)", n, "frame", lambda: [f.to_ndarray(format="gray") for f in av.open(str(video)).decode(video=0)])
    tracker = MarkerTracker(config)
    detect = timed("video: detect + solvePnP (OpenCV)", n, "frame", lambda: [tracker.poses(g) for g in frames])
    total = timed("video: whole conversion", n, "frame", lambda: convert_video([video], config, Path(tempfile.mkdtemp(dir=work)) / "ds", progress=False))
    print(f"  where the time goes: decode {decode / total:.0%}, detection + pose {detect / total:.0%}, "
          f"resample + write + hash {(total - decode - detect) / total:.0%}")

    test_mcap.SECONDS = 60.0
    log = test_mcap.write_json(work / "log.mcap")
    mcap_config = McapConfig.load(test_mcap.write_config(work / "mcap.toml"))
    messages = read_log(log, mcap_config, progress=False).messages
    print(f"MCAP {log.stat().st_size / 1e3:.0f} kB, {messages} JSON messages on 2 topics (50 Hz + 10 Hz), 60 s")
    read = timed("mcap: read + decode + field access", messages, "msg", lambda: read_log(log, mcap_config, progress=False))
    whole = timed("mcap: whole conversion", messages, "msg", lambda: convert_mcap([log], mcap_config, Path(tempfile.mkdtemp(dir=work)) / "ds", progress=False))
    print(f"  where the time goes: reading and decoding {read / whole:.0%}, resample + write + hash {(whole - read) / whole:.0%}")
    shutil.rmtree(work)


if __name__ == "__main__":
    main()
