"""Rollout clips: short videos of a result's saved policy on its evaluation goals, shown on the page.

A clip is an H.264 MP4 with a JSON sidecar of the same name (``Clip``) that says which cell, goals and steps it
shows, when the rendered episode first succeeded and when the recorded evaluation did. The policy is the result's
saved one (its files checked against their recorded sha256), stepped in lockstep with the rest of its evaluation
group as the harness evaluates it, so a clip shows the recorded episodes themselves; MuJoCo renders offscreen
(``MUJOCO_GL=egl``) through Meta-World's ``rgb_array`` mode.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ifobench.data.atomic import write_bytes_atomic, write_json_atomic

if TYPE_CHECKING:
    from ifobench.harness.evaluate import PolicyRef

CLIPS_FOLDER = "clips"
"""the folder beside the markdown and the page that holds the clips"""
CAMERA = "corner2"
"""Meta-World's camera that shows the arm, the object and the goal of every cpu task"""
SIZE = 128
FPS = 20
"""frames a second; the env runs at 80 steps a second, so a clip plays in real time with a frame every 4 steps"""
SUCCESS_GREEN = (40, 200, 70)
BORDER = 3
"""pixels of green frame around an episode from its first ``info["success"]`` on"""


@dataclass(frozen=True)
class Clip:
    """What one rendered clip shows."""

    video: str
    """the MP4's file name, beside this sidecar"""
    suite: str
    submission: str
    task: str
    seed: int
    goal_seed: int
    goals: list[int]
    """the evaluation goals shown, one episode after the other"""
    steps: int
    """env steps shown of each episode"""
    fps: int
    first_success: list[int | None]
    """per goal, the first step with ``info["success"]`` in the rendered episode, or None within ``steps``"""
    recorded_first_success: list[int | None]
    """per goal, the result's own ``first_success_step`` over the whole horizon"""
    policy_sha256: dict[str, str]
    """the sha256 of each file of the saved policy shown, as its result records them"""


def load_clips(folder: Path) -> list[Clip]:
    """Every clip sidecar ``*.json`` in ``folder`` whose video is there too, by file name; none without a folder."""
    clips = []
    for sidecar in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        try:
            clip = Clip(**json.loads(sidecar.read_text()))
        except (json.JSONDecodeError, TypeError) as e:
            raise ValueError(f"{sidecar}: not a clip sidecar with the fields {[f.name for f in fields(Clip)]} ({e})"
                             ) from None
        if Path(clip.video).name != clip.video or not (folder / clip.video).is_file():
            raise ValueError(f"{sidecar}: field 'video': no file '{clip.video}' beside it")
        clips.append(clip)
    return clips


def check_clips(clips: list[Clip], results_dir: Path, folder: Path) -> None:
    """Refuse a clip whose cell has no result under ``results_dir`` any more, or whose result records another saved
    policy than the one the clip shows (the cell was trained again since it was rendered)."""
    for clip in clips:
        sidecar = folder / Path(clip.video).with_suffix(".json")
        result = Path(results_dir) / clip.suite / clip.submission / clip.task / f"seed-{clip.seed}.json"
        if not result.is_file():
            raise ValueError(f"{sidecar}: its cell has no result {result}; remove the clip")
        if json.loads(result.read_text())["checkpoint"]["files"] != clip.policy_sha256:
            raise ValueError(f"{sidecar}: shows another policy than {result} records (sha256 differs); render it "
                             f"again (ifobench leaderboard render {result} --out {folder / clip.video}) or remove it")


def _frame(image: np.ndarray, succeeded: bool) -> np.ndarray:
    """Meta-World's 480 x 480 render (upside down from its cameras) as an upright ``SIZE`` x ``SIZE`` frame, framed
    in green once the episode has succeeded."""
    import cv2

    frame = cv2.resize(np.ascontiguousarray(image[::-1]), (SIZE, SIZE), interpolation=cv2.INTER_AREA)
    if succeeded:
        frame[:BORDER], frame[-BORDER:], frame[:, :BORDER], frame[:, -BORDER:] = (SUCCESS_GREEN,) * 4
    return frame


def _rollout(ref: PolicyRef, task: str, goal_seed: int, group: list[int], shown: int, steps: int, who: str
             ) -> tuple[list[list[np.ndarray]], list[int | None]]:
    """Step the evaluation group ``group`` in lockstep for ``steps`` steps, as ``harness.evaluate.run_group`` does,
    rendering its first ``shown`` episodes every ``80 / FPS`` steps; their frames and first success steps."""
    import torch

    from ifobench.envs import MetaWorldTask
    from ifobench.envs.metaworld import FPS as ENV_FPS
    from ifobench.harness.submission import checked_actions

    torch.set_num_threads(1)
    policy = ref.load()
    envs = [MetaWorldTask(task, goal_seed, render_mode="rgb_array" if i < shown else None, camera_name=CAMERA)
            for i in range(len(group))]
    obs = np.stack([env.reset(options={"goal": g})[0] for env, g in zip(envs, group)])
    policy.reset()
    first: list[int | None] = [None] * len(group)
    frames = [[_frame(env.render(), False)] for env in envs[:shown]]
    for t in range(steps):
        actions = checked_actions(policy.act(obs), len(group), who)
        for i, env in enumerate(envs):
            obs[i], _, _, _, info = env.step(actions[i])
            if first[i] is None and info["success"]:
                first[i] = t + 1
        if (t + 1) % (ENV_FPS // FPS) == 0:
            for i, env in enumerate(envs[:shown]):
                frames[i].append(_frame(env.render(), first[i] is not None))
    for env in envs:
        env.close()
    return frames, first[:shown]


def encode_mp4(frames: list[np.ndarray], fps: int = FPS) -> bytes:
    """RGB frames as a small H.264 MP4 (yuv420p, its index first so that a browser starts playing at once; moving
    the index needs a named file, so it is encoded in a temporary folder)."""
    import av

    with tempfile.TemporaryDirectory(prefix="ifobench-clip-") as tmp:
        file = Path(tmp) / "clip.mp4"
        with av.open(str(file), "w", container_options={"movflags": "+faststart"}) as container:
            stream = container.add_stream("libx264", rate=fps, options={"crf": "30", "preset": "veryslow"})
            stream.width, stream.height, stream.pix_fmt = frames[0].shape[1], frames[0].shape[0], "yuv420p"
            stream.codec_context.thread_count = 1
            for frame in frames:
                container.mux(stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")))
            container.mux(stream.encode())
        return file.read_bytes()


def render_clip(result: Path, out: Path, goals: int = 1, steps: int | None = None, baselines: Path | None = None
                ) -> Clip:
    """Render the saved policy of ``result`` on its first ``goals`` evaluation goals, ``steps`` env steps each (the
    whole horizon by default), one episode after the other, into the MP4 ``out`` and its sidecar beside it."""
    from ifobench.envs import HORIZON
    from ifobench.harness.evaluate import GROUP_SIZE
    from ifobench.harness.reproduce import BASELINES, saved_policy

    result, out = Path(result), Path(out)
    if out.suffix != ".mp4":
        raise ValueError(f"{out}: a clip is written as .mp4")
    record, ref = saved_policy(result, Path(baselines or BASELINES))
    recorded = record["evaluation"]["episodes"]
    steps = HORIZON if steps is None else steps
    if not 1 <= goals <= len(recorded) or not 1 <= steps <= HORIZON:
        raise ValueError(f"{result}: --goals must be 1 to {len(recorded)} and --steps 1 to {HORIZON}")
    order = [e["goal"] for e in recorded]
    frames: list[np.ndarray] = []
    first: list[int | None] = []
    for start in range(0, goals, GROUP_SIZE):
        group = order[start : start + GROUP_SIZE]
        shown, successes = _rollout(ref, record["task"], record["evaluation"]["goal_seed"], group,
                                    min(goals - start, len(group)), steps, f"submission '{record['submission']['name']}'")
        frames += [f for episode in shown for f in episode]
        first += successes
    clip = Clip(video=out.name, suite=record["suite"]["name"], submission=record["submission"]["name"],
                task=record["task"], seed=record["seed"], goal_seed=record["evaluation"]["goal_seed"],
                goals=order[:goals], steps=steps, fps=FPS, first_success=first,
                recorded_first_success=[e["first_success_step"] for e in recorded[:goals]],
                policy_sha256=dict(record["checkpoint"]["files"]))
    write_bytes_atomic(out, encode_mp4(frames))
    write_json_atomic(out.with_suffix(".json"), asdict(clip))
    return clip
