"""``ifobench leaderboard``: build the tables and the page, re-run a cell to check it, re-evaluate saved policies,
render a saved policy's rollouts as a clip."""

from __future__ import annotations

import argparse

from ifobench.cli.types import positive

NAME = "leaderboard"


def register(groups: argparse._SubParsersAction) -> None:
    parser = groups.add_parser(NAME, help="build result tables and verify result cells")
    commands = parser.add_subparsers(dest="command", required=True)
    build = commands.add_parser("build", help="write leaderboard/README.md, its plots and leaderboard/index.html from "
                                              "leaderboard/results")
    build.add_argument("--results", help="results directory (default: leaderboard/results)")
    build.add_argument("--out", help="output markdown file (default: leaderboard/README.md)")
    build.add_argument("--baselines", help="submission folders the cells must match (default: baselines/)")
    build.add_argument("--comparisons", help="pairs of submissions to compare (default: benchmark/comparisons.toml)")
    build.add_argument("--explanations", help="measured explanations of rows (default: leaderboard/explanations.toml)")
    build.add_argument("--no-plots", dest="plots", action="store_false",
                       help="write the markdown without the plots folder beside it")
    build.add_argument("--no-page", dest="page", action="store_false",
                       help="do not write the page (index.html) beside the markdown")
    build.set_defaults(func=_build)
    verify = commands.add_parser("verify", help="re-run one result cell and say whether it reproduces")
    verify.add_argument("result", help="a result JSON under leaderboard/results")
    verify.add_argument("--retrain", action="store_true", help="retrain from the recorded config instead of re-evaluating the saved policy")
    verify.add_argument("--tolerance", type=float, default=0.1, help="allowed |success-rate difference| when retraining")
    verify.add_argument("--workers", type=positive, default=1, help="evaluation worker processes")
    verify.add_argument("--baselines", help="the only folder whose submissions a result may name (default: baselines/)")
    verify.set_defaults(func=_verify)
    reevaluate = commands.add_parser("reevaluate", help="evaluate result cells' saved policies again with this harness and record it")
    reevaluate.add_argument("results", nargs="+", help="result JSONs under leaderboard/results")
    reevaluate.add_argument("--workers", type=positive, default=1, help="evaluation worker processes")
    reevaluate.add_argument("--accept-changes", action="store_true",
                            help="write the new evaluation even where episodes do not reproduce the recorded ones (for "
                                 "when the harness's evaluation itself changed)")
    reevaluate.add_argument("--baselines", help="the only folder whose submissions a result may name (default: baselines/)")
    reevaluate.set_defaults(func=_reevaluate)
    render = commands.add_parser("render", help="render a result's saved policy on its evaluation goals as an MP4 clip "
                                                "(and a JSON sidecar beside it) for the page")
    render.add_argument("result", help="a result JSON under leaderboard/results")
    render.add_argument("--out", required=True, help="the .mp4 to write (the page shows those in leaderboard/clips/)")
    render.add_argument("--goals", type=positive, default=1, help="how many of its evaluation goals, one after the other")
    render.add_argument("--steps", type=positive, help="env steps of each episode (default: the whole horizon)")
    render.add_argument("--baselines", help="the only folder whose submissions a result may name (default: baselines/)")
    render.set_defaults(func=_render)


def _build(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ifobench.harness.results import REPO_ROOT, RESULTS_DIR
    from ifobench.leaderboard import COMPARISONS, EXPLANATIONS, LEADERBOARD_README, build

    results = Path(args.results) if args.results else RESULTS_DIR
    baselines = Path(args.baselines) if args.baselines else REPO_ROOT / "baselines"
    comparisons = Path(args.comparisons) if args.comparisons else COMPARISONS
    explanations = Path(args.explanations) if args.explanations else EXPLANATIONS
    out = build(results, Path(args.out) if args.out else LEADERBOARD_README, baselines, comparisons, args.plots,
                explanations, args.page)
    print(f"wrote {out}")
    return 0


def _verify(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ifobench.harness.reproduce import BASELINES, reproduce

    baselines = Path(args.baselines) if args.baselines else BASELINES
    report = reproduce(args.result, retrain=args.retrain, tolerance=args.tolerance, workers=args.workers,
                       baselines=baselines)
    print(report.summary)
    return 0 if report.reproduced else 1


def _reevaluate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tqdm import tqdm

    from ifobench.harness.reproduce import BASELINES, reevaluate

    baselines = Path(args.baselines) if args.baselines else BASELINES
    for result in tqdm(args.results, desc="re-evaluate", unit="cell", disable=len(args.results) == 1):
        tqdm.write(reevaluate(result, workers=args.workers, baselines=baselines, accept_changes=args.accept_changes))
    return 0


def _render(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ifobench.leaderboard.clips import render_clip

    clip = render_clip(Path(args.result), Path(args.out), args.goals, args.steps,
                       Path(args.baselines) if args.baselines else None)
    shown = ", ".join(f"goal {g}: first success at {s} (recorded {r})"
                      for g, s, r in zip(clip.goals, clip.first_success, clip.recorded_first_success))
    print(f"wrote {args.out}: {clip.submission} / {clip.task} / seed {clip.seed}, {clip.steps} steps each; {shown}")
    return 0
