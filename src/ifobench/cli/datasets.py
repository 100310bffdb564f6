"""``ifobench datasets``: convert sources into state-only LeRobot datasets, describe and verify them."""

from __future__ import annotations

import argparse
import json

from ifobench.cli.types import non_negative, positive

NAME = "datasets"


def register(groups: argparse._SubParsersAction) -> None:
    parser = groups.add_parser(NAME, help="convert, describe and verify state-only datasets")
    commands = parser.add_subparsers(dest="command", required=True)

    convert = commands.add_parser("convert", help="convert a source into a state-only LeRobot v3.0 dataset")
    sources = convert.add_subparsers(dest="source", required=True)
    scripted = sources.add_parser("scripted", help="roll out Meta-World's scripted experts")
    scripted.add_argument("--tasks", required=True, help="mt10, mt50 or a comma list such as reach-v3,push-v3")
    scripted.add_argument("--episodes", type=positive, required=True, help="episodes per task (goal = episode %% 50)")
    scripted.add_argument("--seed", type=non_negative, default=0, help="demo goal seed (never the evaluation seed)")
    scripted.add_argument("--out", required=True, help="new or empty output directory")
    scripted.add_argument("--keep-actions", action="store_true", help="also write the expert's actions (oracle track)")
    scripted.add_argument("--keep-rewards", action="store_true", help="also write Meta-World's reward as next.reward")
    scripted.add_argument("--action-noise", type=float, default=0.0, help="std of Gaussian noise on expert actions")
    scripted.add_argument(
        "--only-success", action=argparse.BooleanOptionalAction, default=True,
        help="drop (and count) episodes in which the expert never succeeds",
    )
    scripted.add_argument("--workers", type=positive, default=1, help="parallel rollout processes")
    scripted.set_defaults(func=_convert_scripted)

    video = sources.add_parser("video", help="track fiducial markers in videos seen by a calibrated camera")
    video.add_argument("videos", nargs="+", metavar="VIDEO", help="video files; each gives one episode (or more, split at long gaps)")
    video.add_argument("--config", required=True, help="TOML: camera, markers -> state slots, fps, gap handling")
    video.add_argument("--out", required=True, help="new or empty output directory")
    video.set_defaults(func=_convert_video)

    mcap = sources.add_parser("mcap", help="map topics and fields of MCAP robot logs (JSON, ROS 2, protobuf) to states")
    mcap.add_argument("files", nargs="+", metavar="FILE", help="MCAP files or rosbag2 folders (metadata.yaml); each file is one episode unless the config names an episode_topic")
    mcap.add_argument("--config", required=True, help="TOML: topics/fields -> state slots, fps, gap handling, episode_topic")
    mcap.add_argument("--out", required=True, help="new or empty output directory")
    mcap.set_defaults(func=_convert_mcap)

    hub = sources.add_parser("hub", help="state-only version of a LeRobot v3.0 dataset from the Hugging Face hub")
    hub.add_argument("repo_id", metavar="REPO_ID", help="hub dataset id such as lerobot/metaworld_mt50, or a local copy")
    hub.add_argument("--out", required=True, help="new or empty output directory")
    hub.add_argument("--revision", help="branch, tag or commit to fetch (default: main)")
    hub.add_argument("--state-key", default="observation.environment_state", help="source feature that becomes observation.state")
    hub.add_argument("--keep-actions", action="store_true", help="also keep the source's actions (oracle track)")
    hub.add_argument("--keep-rewards", action="store_true", help="also keep next.reward")
    hub.add_argument("--keep-images", action="store_true", help="also fetch the videos and keep every image feature as a video feature")
    hub.add_argument("--endpoint", help="hub address (default: $HF_ENDPOINT or huggingface.co)")
    hub.add_argument("--cache-dir", help="huggingface_hub cache directory (default: $HF_HOME/hub)")
    hub.set_defaults(func=_convert_hub)

    calibrate = commands.add_parser("calibrate", help="camera intrinsics and distortion from images of a checkerboard or ChArUco board")
    calibrate.add_argument("images", nargs="+", metavar="IMAGE", help="photos of the board in varied poses, all at the video's resolution")
    calibrate.add_argument("--board", choices=("checkerboard", "charuco"), default="checkerboard", help="board type (default: checkerboard)")
    calibrate.add_argument("--rows", type=positive, required=True, help="squares along the board's height (not inner corners)")
    calibrate.add_argument("--cols", type=positive, required=True, help="squares along the board's width (not inner corners)")
    calibrate.add_argument("--square", type=float, required=True, help="side of one square in metres")
    calibrate.add_argument("--marker", type=float, help="ChArUco: side of one marker in metres")
    calibrate.add_argument("--dictionary", default="DICT_4X4_50", help="ChArUco: marker dictionary (default: DICT_4X4_50)")
    calibrate.add_argument("--out", required=True, help="new TOML file; a video config reads its [camera] table")
    calibrate.set_defaults(func=_calibrate)

    listing = commands.add_parser("list", help="the datasets described by dataset cards (downloaded, or built here)")
    listing.add_argument("--cards", help="folder of dataset cards (default: the repository's datasets/)")
    listing.set_defaults(func=_list)

    download = commands.add_parser("download", help="download a published dataset, resume if interrupted, verify its sha256")
    download.add_argument("name", metavar="NAME", help="a name from `ifobench datasets list`")
    download.add_argument("--out", help="new or empty output directory (default: downloads/NAME)")
    download.add_argument("--cards", help="folder of dataset cards (default: the repository's datasets/)")
    download.set_defaults(func=_download)

    build = commands.add_parser("build", help="rebuild a recipe card's dataset here and check every file's sha256 against the card")
    build.add_argument("name", metavar="NAME", help="a recipe card's name from `ifobench datasets list`")
    build.add_argument("--out", help="new or empty output directory (default: downloads/NAME)")
    build.add_argument("--workers", type=positive, default=1, help="parallel rollout processes (the files are the same)")
    build.add_argument("--cards", help="folder of dataset cards (default: the repository's datasets/)")
    build.set_defaults(func=_build)

    export = commands.add_parser(
        "export-lerobot", help="write a dataset with actions in LeRobot's Meta-World layout, for lerobot-train",
        description="observation.state becomes the 4-d hand and gripper, observation.environment_state the 39-d "
                    "Meta-World observation (LeRobot's own Meta-World layout); other features are copied. The source "
                    "is checked first and left as it is; the export carries its own provenance and sha256.")
    export.add_argument("src", metavar="SRC", help="an ifobench dataset with an action column (convert --keep-actions)")
    export.add_argument("--out", required=True, help="new or empty output directory")
    export.set_defaults(func=_export_lerobot)

    info = commands.add_parser("info", help="episodes, frames, tasks, features and provenance of a dataset")
    info.add_argument("dir")
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.set_defaults(func=_info)

    verify = commands.add_parser("verify", help="check schema, counts, index continuity and every file's sha256")
    verify.add_argument("dir")
    verify.set_defaults(func=_verify)


def _convert_scripted(args: argparse.Namespace) -> int:
    from ifobench.converters.scripted import ScriptedRecipe, convert_scripted
    from ifobench.data.atomic import check_output_dir
    from pathlib import Path

    if args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")
    recipe = ScriptedRecipe(
        tasks=tuple(args.tasks.split(",")),
        episodes=args.episodes,
        seed=args.seed,
        action_noise=args.action_noise,
        keep_actions=args.keep_actions,
        keep_rewards=args.keep_rewards,
        only_success=args.only_success,
    )
    check_output_dir(Path(args.out))
    out = convert_scripted(recipe, args.out, workers=args.workers)
    _print_summary(out)
    return 0


def _convert_video(args: argparse.Namespace) -> int:
    from ifobench.converters.video import VideoConfig, convert_video

    return _convert_configured(args, VideoConfig.load, convert_video, args.videos)


def _convert_mcap(args: argparse.Namespace) -> int:
    from ifobench.converters.mcap import McapConfig, convert_mcap

    return _convert_configured(args, McapConfig.load, convert_mcap, args.files)


def _convert_configured(args: argparse.Namespace, load_config, convert, inputs: list[str]) -> int:
    """Converters driven by a config file: load and check it and ``--out`` first, then convert and report."""
    from pathlib import Path

    from ifobench.data.atomic import check_output_dir

    config = load_config(args.config)
    check_output_dir(Path(args.out))
    out = convert(inputs, config, args.out)
    _print_summary(out)
    _print_inputs(out)
    return 0


def _convert_hub(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ifobench.converters.hub import HubRecipe, convert_hub
    from ifobench.data.atomic import check_output_dir

    recipe = HubRecipe(args.repo_id, args.revision, args.state_key, args.keep_actions, args.keep_rewards,
                       args.keep_images, args.endpoint, args.cache_dir)
    check_output_dir(Path(args.out))
    _print_summary(convert_hub(recipe, args.out))
    return 0


def _export_lerobot(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ifobench.converters.lerobot_layout import export_lerobot
    from ifobench.data.atomic import check_output_dir

    check_output_dir(Path(args.out))
    _print_summary(export_lerobot(args.src, args.out))
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ifobench.converters.calibration import Board, calibrate, write_camera
    from ifobench.data.atomic import check_new_file

    board = Board(args.board, args.rows, args.cols, args.square, args.marker, args.dictionary)
    check_new_file(Path(args.out))
    calibration = calibrate(args.images, board)
    out = write_camera(calibration, board, args.out)
    (fx, _, cx), (_, fy, cy), _ = calibration.matrix
    print(f"camera    {out}: fx {fx:.2f} fy {fy:.2f} cx {cx:.2f} cy {cy:.2f} px at {calibration.image_size[0]}x{calibration.image_size[1]}")
    print(f"views     {len(calibration.used)} of {len(args.images)} images; RMS reprojection error {calibration.rms_px:.3f} px")
    for path in calibration.skipped:
        print(f"skipped   {path}: no {board.describe()} found")
    return 0


def _cards(args: argparse.Namespace) -> dict:
    from ifobench.data.download import CARDS_DIR, cards

    return cards(args.cards or CARDS_DIR)


def _list(args: argparse.Namespace) -> int:
    found = _cards(args)
    if not found:
        print("no dataset cards yet (see datasets/README.md for the card format)")
    for card in found.values():
        where = card.location + (f"@{card.revision}" if card.revision else "")
        print(f"{card.name:<28} {card.size / 1e6:9.1f} MB  {card.license:<12} {card.kind}:{where}")
        print(f"{'':<28} {card.description}")
    return 0


def _card(args: argparse.Namespace):
    found = _cards(args)
    if args.name not in found:
        raise ValueError(f"unknown dataset {args.name!r} (known: {', '.join(found) or 'none'})")
    return found[args.name]


def _download(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ifobench.data.download import download

    out = download(_card(args), args.out or Path("downloads") / args.name)
    print(f"{out}: downloaded, sha256 verified")
    return 0


def _build(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ifobench.data.download import build

    if args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")
    card = _card(args)
    out = build(card, args.out or Path("downloads") / args.name, workers=args.workers)
    print(f"{out}: built from {card.path.name}, sha256 of all {len(card.files)} files match the card")
    return 0


def _print_inputs(root) -> None:
    """One line per input file of a video or MCAP conversion: episodes made, gaps split at, what was dropped."""
    from ifobench.data.verify import summary

    for entry in (summary(root)["source"] or {}).get("inputs", []):
        gaps = ", ".join(f"{a:.2f}-{b:.2f}s" for a, b in entry["gaps_s"]) or "none"
        line = f"input     {entry['file']}: {entry['episodes']} episode(s), long gaps {gaps}"
        print(line + "".join(f"; dropped {d}" for d in entry["dropped"]))


def _print_summary(root, as_json: bool = False) -> None:
    from ifobench.data.verify import summary

    s = summary(root)
    if as_json:
        print(json.dumps(s, indent=2))
        return
    print(f"dataset   {s['path']}  (LeRobot {s['codebase_version']}, {s['fps']} fps)")
    print(f"episodes  {s['episodes']}   frames {s['frames']}")
    print(f"tasks     {', '.join(s['tasks'])}")
    print("features  " + ", ".join(f"{k} {v['dtype']}{v['shape']}" for k, v in s["features"].items()))
    source = s["source"] or {}
    if source:
        print(f"source    {source.get('kind')}")
        for key in ("expert_success_rate", "dropped_failures"):
            if source.get(key):
                print(f"{key:<9} " + ", ".join(f"{t}: {v:.2f}" if isinstance(v, float) else f"{t}: {v}" for t, v in source[key].items()))


def _info(args: argparse.Namespace) -> int:
    _print_summary(args.dir, as_json=args.json)
    return 0


def _verify(args: argparse.Namespace) -> int:
    import sys

    from ifobench.data.verify import verify

    problems = verify(args.dir)
    for line in problems:
        print(line, file=sys.stderr)
    if problems:
        print(f"ifobench: error: {args.dir}: {len(problems)} problem(s) found", file=sys.stderr)
        return 1
    print(f"{args.dir}: OK")
    return 0
