"""The leaderboard: ``leaderboard/README.md`` and ``leaderboard/index.html``, built from the result JSONs the
runner writes.

The package is the data flow: ``cells`` loads and checks the result files and groups them into one table per suite,
``stats`` computes every number once per suite, ``tables`` formats the tables once, and each renderer (``markdown``,
``plots``, ``page``) reads those computed tables; ``clips`` renders rollout videos of saved policies for the page.
"""

from __future__ import annotations

from pathlib import Path

from ifobench.data.atomic import write_text_atomic
from ifobench.harness.results import REPO_ROOT
from ifobench.leaderboard.cells import load_cells, load_comparisons, load_explanations, make_suite
from ifobench.leaderboard.clips import CLIPS_FOLDER, check_clips, load_clips
from ifobench.leaderboard.markdown import render
from ifobench.leaderboard.page import PAGE
from ifobench.leaderboard.page import render as render_page
from ifobench.leaderboard.stats import (
    PROFILE_THRESHOLDS,
    aggregate,
    half_success_step,
    iqm,
    normalised_auc,
    oscillation,
    performance_profiles,
    pooled_spread,
    probability_of_improvement,
    seed_spread,
    summarise,
    wilson_interval,
)

LEADERBOARD_README = REPO_ROOT / "leaderboard" / "README.md"
COMPARISONS = REPO_ROOT / "benchmark" / "comparisons.toml"
EXPLANATIONS = REPO_ROOT / "leaderboard" / "explanations.toml"
"""the measured explanations of rows that would surprise a reader (a failure, a big win)"""
PLOTS_FOLDER = "plots"
"""the folder beside the markdown that holds the plots"""

__all__ = [
    "CLIPS_FOLDER",
    "COMPARISONS",
    "EXPLANATIONS",
    "LEADERBOARD_README",
    "PAGE",
    "PLOTS_FOLDER",
    "PROFILE_THRESHOLDS",
    "aggregate",
    "build",
    "half_success_step",
    "iqm",
    "load_cells",
    "load_clips",
    "load_explanations",
    "make_suite",
    "normalised_auc",
    "oscillation",
    "performance_profiles",
    "pooled_spread",
    "probability_of_improvement",
    "seed_spread",
    "wilson_interval",
]


def _label(results_dir: Path) -> str:
    """The results folder as a reader would type it: relative to the repository when inside it."""
    resolved = results_dir.resolve()
    return resolved.relative_to(REPO_ROOT).as_posix() if resolved.is_relative_to(REPO_ROOT) else str(resolved)


def build(results_dir: Path, out: Path, baselines: Path | None = None, comparisons: Path | None = None,
          plots: bool = True, explanations: Path | None = None, page: bool = True) -> Path:
    """Read every result under ``results_dir`` and write the markdown leaderboard to ``out`` (atomically); with
    ``baselines``, every cell of a submission kept there must match its current ``submission.toml``; with
    ``comparisons``, a toml of ``[[comparison]]`` pairs, the paired comparisons are shown too; with ``plots``, the
    plots go to ``PLOTS_FOLDER`` beside ``out`` and the markdown embeds them; with ``explanations``, a toml of
    ``[[explanation]]`` tables, the rows it explains link to their measured explanation; with ``page``, the page
    ``PAGE`` beside ``out`` shows the same tables, the plots and the clips in ``CLIPS_FOLDER`` beside it."""
    results_dir, out = Path(results_dir), Path(out)
    pairs = load_comparisons(comparisons) if comparisons is not None else []
    explained = load_explanations(explanations) if explanations is not None else {}
    cells = load_cells(results_dir, baselines)
    suites = dict.fromkeys(c.suite for c in cells)
    stats = [summarise(make_suite(s, [c for c in cells if c.suite == s]), pairs) for s in suites]
    clips = load_clips(out.parent / CLIPS_FOLDER) if page else []
    check_clips(clips, results_dir, out.parent / CLIPS_FOLDER)  # before anything is written
    written = []
    if plots:
        from ifobench.leaderboard.plots import render as render_plots

        written = render_plots(stats, out.parent / PLOTS_FOLDER)
    label = _label(results_dir)
    write_text_atomic(out, render(stats, label, written, PLOTS_FOLDER, explained))
    if page:
        write_text_atomic(out.parent / PAGE, render_page(stats, label, written, PLOTS_FOLDER, clips, explained))
    return out
