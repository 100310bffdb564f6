"""The page renderer: ``leaderboard/index.html`` from the computed ``SuiteStats``, one self-contained file.

It shows the tables markdown.py shows (built once in ``tables``, their text converted from markdown's inline
markup), sortable by clicking a column header; the plots and rollout clips beside it by relative path; the
provenance, the notes and how to submit. The style and script are inline and a Content-Security-Policy allows
nothing from any other host, so the page works opened as a file and served by ``python -m http.server``.
"""

from __future__ import annotations

import html
import re
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from ifobench.leaderboard.cells import TRACKS, Explanation
from ifobench.leaderboard.clips import CLIPS_FOLDER, Clip
from ifobench.leaderboard.markdown import render_explanations, render_notes, render_provenance
from ifobench.leaderboard.stats import SuiteStats
from ifobench.leaderboard.tables import (
    DISTANCE_TITLE,
    Entry,
    Table,
    distance_table,
    submission_metrics_table,
    track_table,
)

if TYPE_CHECKING:
    from ifobench.leaderboard.plots import Plot

PAGE = "index.html"
"""the page's file name, beside the markdown"""

_INLINE = re.compile(r"`([^`]+)`|\*\*(.+?)\*\*|\*(.+?)\*|\[([^\]]+)\]\(([^)\s]+)\)")
_LOCAL_LINK = re.compile(r"[^:]+")
"""a link without a scheme: an anchor or a relative path, never another host"""


def inline(markdown: str) -> str:
    """One line of markdown's inline markup (`code`, **strong**, *emphasis*, [label](local link)) as HTML; every
    other character is escaped, and a link to another scheme or host stays text."""
    parts, last = [], 0
    for match in _INLINE.finditer(markdown):
        parts.append(html.escape(markdown[last:match.start()]))
        code, strong, emphasis, label, href = match.groups()
        if code is not None:
            parts.append(f"<code>{html.escape(code)}</code>")
        elif strong is not None:
            parts.append(f"<strong>{inline(strong)}</strong>")
        elif emphasis is not None:
            parts.append(f"<em>{inline(emphasis)}</em>")
        elif _LOCAL_LINK.fullmatch(href):
            parts.append(f'<a href="{html.escape(href)}">{inline(label)}</a>')
        else:
            parts.append(html.escape(match.group(0)))
        last = match.end()
    return "".join(parts) + html.escape(markdown[last:])


def _blocks(lines: Sequence[str]) -> str:
    """Markdown lines of headings, paragraphs and ``- `` items as HTML (the sections markdown.py writes)."""
    out, items = [], []
    for line in [*lines, ""]:
        if line.startswith("- "):
            items.append(f"<li>{inline(line[2:])}</li>")
            continue
        if items:
            out.append("<ul>" + "".join(items) + "</ul>")
            items = []
        if line.startswith("### "):
            out.append(f"<h3>{inline(line[4:])}</h3>")
        elif line:
            out.append(f"<p>{inline(line)}</p>")
    return "\n".join(out)


def _entry(entry: Entry, tag: str = "td") -> str:
    key = "" if entry.key is None else html.escape(repr(float(entry.key)) if isinstance(entry.key, float) else str(entry.key))
    return f'<{tag} data-sort="{key}">{inline(entry.text)}</{tag}>'


def _table(table: Table, label: str) -> str:
    """A computed table, sortable by any column (the script below)."""
    head = "".join(f'<th scope="col" title="sort by this column">{inline(h)}</th>' for h in table.header)
    body = "\n".join("<tr>" + "".join(_entry(e) for e in row) + "</tr>" for row in table.rows)
    return (f'<div class="scroll"><table class="sortable" aria-label="{html.escape(label)}">\n<thead><tr>{head}</tr>'
            f"</thead>\n<tbody>\n{body}\n</tbody></table></div>")


def _plots(plots: Sequence[Plot], folder: str) -> str:
    figures = [f'<figure><img src="{html.escape(f"{folder}/{p.file}")}" alt="{html.escape(p.caption)}">'
               f"<figcaption>{inline(p.caption)}</figcaption></figure>" for p in plots]
    return "<h3>Plots</h3>\n" + ("\n".join(figures) if figures else "<p>No plots in this build.</p>")


def _first_success(step: int | None) -> str:
    return "no success" if step is None else f"success at step {step}"


def _clips(clips: Sequence[Clip]) -> str:
    """The rollout clips of one suite, or how to render one."""
    figures = []
    for clip in clips:
        shown = "; ".join(f"goal {g}: {_first_success(s)} (evaluation: {_first_success(r)})"
                          for g, s, r in zip(clip.goals, clip.first_success, clip.recorded_first_success))
        caption = (f"`{clip.submission}` on `{clip.task}`, seed {clip.seed}, evaluation goals of goal seed "
                   f"{clip.goal_seed}, {clip.steps} steps each at {clip.fps} fps: {shown}.")
        figures.append(f'<figure class="clip"><video src="{html.escape(f"{CLIPS_FOLDER}/{clip.video}")}" muted loop '
                       f'autoplay playsinline controls preload="auto" width="192" height="192"></video>'
                       f"<figcaption>{inline(caption)}</figcaption></figure>")
    how = inline("Render one with `ifobench leaderboard render leaderboard/results/<suite>/<submission>/<task>/"
                 "seed-<n>.json --out leaderboard/clips/<name>.mp4`; the frame turns green from the first success.")
    return "<h3>Rollout clips</h3>\n" + "\n".join(figures) + f"\n<p>{how}</p>"


HOW_TO_SUBMIT = [
    "A submission is a folder with a `submission.toml` (`name`, `track` = `ifo` or `oracle`, `entry_point` = "
    "`module:Class`, `paper`, `[hyperparameters]`) and a class with `train(demos, make_env, budget, seed, log)` "
    "that returns a policy with `act`, `reset`, `save` and `load` (the repository's README has the details).",
    "Run every cell of a suite: `ifobench bench run path/to/submission --suite cpu` (resumable; one JSON and one "
    "saved policy per task and seed, under `leaderboard/results/cpu/<name>/`).",
    "Check a cell re-evaluates exactly: `ifobench leaderboard verify leaderboard/results/cpu/<name>/reach-v3/"
    "seed-0.json`; then `ifobench leaderboard build` writes the tables, the plots and this page.",
    "Open a pull request with the submission folder under `baselines/`, its result files and saved policies; "
    "reviewers re-run cells with `ifobench leaderboard verify` (add `--retrain` to train again).",
]

STYLE = """
body { font: 15px/1.45 system-ui, sans-serif; margin: 0 auto; max-width: 120rem; padding: 0 1.5rem 3rem; color: #222; }
code { font-size: 0.92em; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; margin: 0.5rem 0 1.5rem; font-size: 0.92em; }
th, td { border-bottom: 1px solid #ddd; padding: 0.25rem 0.5rem; text-align: left; white-space: nowrap; }
th { cursor: pointer; background: #f4f4f4; position: sticky; top: 0; user-select: none; }
th[aria-sort="descending"]::after { content: " \\25BC"; }
th[aria-sort="ascending"]::after { content: " \\25B2"; }
tbody tr:hover { background: #f8f8ff; }
figure { display: inline-block; margin: 0 1.5rem 1.5rem 0; vertical-align: top; max-width: 100%; }
figure img { max-width: 100%; }
figure.clip { width: 192px; }
figcaption { font-size: 0.85em; color: #555; max-width: 60rem; }
details { margin: 1rem 0; }
"""

SCRIPT = """
"use strict";
// Click a column header (or press Enter on it) to sort its table by that column, again to reverse. Cells sort by
// data-sort: numbers as numbers, names alphabetically; an empty key (a missing or incomplete number) goes last.
function compareKeys(a, b) {
  const x = Number(a), y = Number(b);
  return Number.isNaN(x) || Number.isNaN(y) ? a.localeCompare(b) : x - y;
}
function sortTable(table, th) {
  const column = th.cellIndex, body = table.tBodies[0], rows = Array.from(body.rows);
  const key = row => row.cells[column].dataset.sort;
  const numeric = rows.some(row => key(row) !== "" && !Number.isNaN(Number(key(row))));
  const current = th.getAttribute("aria-sort");
  const descending = current ? current === "ascending" : numeric;
  for (const other of th.parentNode.cells) other.removeAttribute("aria-sort");
  th.setAttribute("aria-sort", descending ? "descending" : "ascending");
  rows.sort((a, b) => {
    const x = key(a), y = key(b);
    if (x === "" || y === "") return (x === "") - (y === "");
    return (descending ? -1 : 1) * compareKeys(x, y);
  });
  body.append(...rows);
}
for (const table of document.querySelectorAll("table.sortable")) {
  for (const th of table.tHead.rows[0].cells) {
    th.tabIndex = 0;
    th.addEventListener("click", () => sortTable(table, th));
    th.addEventListener("keydown", event => {
      if (event.key === "Enter" || event.key === " ") { event.preventDefault(); sortTable(table, th); }
    });
  }
}
"""

POLICY = ("default-src 'none'; img-src 'self' data:; media-src 'self'; style-src 'unsafe-inline'; "
          "script-src 'unsafe-inline'")
"""nothing from another host; the page's own folder for the plots and clips"""


def _suite(stats: SuiteStats, results_label: str, plots: Sequence[Plot], plots_folder: str, clips: Sequence[Clip],
           explanations: Mapping[str, Explanation]) -> str:
    name = stats.table.name
    parts = [f'<section id="suite-{html.escape(name)}">', f"<h2>Suite <code>{html.escape(name)}</code></h2>"]
    for track in TRACKS:
        parts.append(f"<h3>Track <code>{track}</code>: {html.escape(TRACKS[track])}</h3>")
        if not any(r.track == track for r in stats.table.rows):
            parts.append(f"<p>No <code>{track}</code> submission yet.</p>")
        parts.append(_table(track_table(stats, track, explanations, aggregates_first=True), f"suite {name}, track {track}"))
    why = render_explanations(stats, explanations)
    if why:
        parts.append('<div id="why-these-rows-read-as-they-do">' + _blocks(why) + "</div>")
    parts += ["<h3>Sample efficiency and repeatability</h3>",
              _table(submission_metrics_table(stats), f"suite {name}, sample efficiency and repeatability")]
    if stats.distances:
        parts += [f"<h3>{html.escape(DISTANCE_TITLE)}</h3>", _table(distance_table(stats), f"suite {name}, {DISTANCE_TITLE}")]
    parts += [_plots([p for p in plots if p.suite == name], plots_folder),
              _clips([c for c in clips if c.suite == name]),
              "<h3>Provenance</h3>", _blocks(render_provenance(stats, results_label)),
              "<details><summary>How each column is computed, and the papers</summary>",
              _blocks(render_notes(stats)), "</details>", "</section>"]
    return "\n".join(parts)


def render(suites: list[SuiteStats], results_label: str, plots: Sequence[Plot] = (), plots_folder: str = "",
           clips: Sequence[Clip] = (), explanations: Mapping[str, Explanation] | None = None) -> str:
    """The whole page: per suite, the track tables, the measured explanations, the sample efficiency and
    repeatability, the distances to the expert's states, the plots (``plots``, in ``plots_folder`` beside the page), the rollout clips, the provenance and
    the notes; then how to submit. Tables and numbers are those of the markdown (``leaderboard/README.md``)."""
    nav = " · ".join(f'<a href="#suite-{html.escape(s.table.name)}">{html.escape(s.table.name)}</a>' for s in suites)
    body = ["<h1>ifobench leaderboard</h1>",
            f"<p>{inline(f'Written by `ifobench leaderboard build` from `{results_label}`; the same numbers as ')}"
            f'<a href="README.md">README.md</a>, which also has the paired comparisons, the per-seed rates and the '
            f"learning curves. Click a column header to sort.</p>",
            f"<nav>Suites: {nav} · <a href=\"#how-to-submit\">how to submit</a></nav>" if suites else
            "<p>No results yet.</p>"]
    body += [_suite(s, results_label, plots, plots_folder, clips, explanations or {}) for s in suites]
    body += ['<section id="how-to-submit"><h2>How to submit</h2><ol>',
             *(f"<li>{inline(step)}</li>" for step in HOW_TO_SUBMIT), "</ol></section>"]
    return "\n".join([
        "<!doctype html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
        f'<meta http-equiv="Content-Security-Policy" content="{POLICY}">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">', '<link rel="icon" href="data:,">',
        "<title>ifobench leaderboard</title>", f"<style>{STYLE}</style>", "</head>", "<body>", *body,
        f"<script>{SCRIPT}</script>", "</body>", "</html>", ""])
