"""The page in a real browser: headless Chromium (driven by selenium) opens ``index.html`` as built from real cells,
served on 127.0.0.1 and opened as a file, and nothing it shows may be broken; the rollout clip on it is rendered by
MuJoCo from a real cell's saved policy and must show that cell's recorded episode."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from functools import partial
from http.server import SimpleHTTPRequestHandler
from pathlib import Path

import numpy as np
import pytest

from _checks import tiny_suite, walker_submission
from _servers import serve
from ifobench.cli import main
from ifobench.harness.errors import ProtocolError
from ifobench.harness.runner import run_cell
from ifobench.harness.submission import load_submission
from ifobench.harness.suite import load_suite
from ifobench.leaderboard import CLIPS_FOLDER, PAGE, build, load_clips
from ifobench.leaderboard.clips import check_clips, render_clip

REPO = Path(__file__).resolve().parents[1]
INSTALL = "apt-get install -y chromium chromium-driver"
SUBMISSIONS = {"ifo": ["expert", "random", "walker"], "oracle": ["expert", "random"]}
"""the rows each track's table must show: the references are in both"""
CLIP_STEPS = 60
"""steps of the clip: the expert's episode on the first evaluation goal succeeds at step 54"""


@pytest.fixture(scope="module")
def board(tmp_path_factory) -> Path:
    """The page of one real cell each of the scripted expert, random and a walker (ifo) on a one-task suite, with a
    clip of the expert's first evaluation goal rendered by ``ifobench leaderboard render``."""
    tmp = tmp_path_factory.mktemp("page")
    (tmp / "page.toml").write_text(tiny_suite("page"))
    suite = load_suite(tmp / "page.toml")
    for folder in (REPO / "baselines" / "expert", REPO / "baselines" / "random", walker_submission(tmp / "walker")):
        run_cell(load_submission(folder), suite, "reach-v3", 0, results_dir=tmp / "results", cache=tmp / "cache")
    expert = tmp / "results" / "page" / "expert" / "reach-v3" / "seed-0.json"
    clip = tmp / "board" / CLIPS_FOLDER / "expert-reach-v3.mp4"
    assert main(["leaderboard", "render", str(expert), "--steps", str(CLIP_STEPS), "--out", str(clip)]) == 0
    build(tmp / "results", tmp / "board" / "README.md")
    return tmp / "board"


def test_a_clip_shows_the_recorded_episode_in_real_time(board):
    import av

    [clip] = load_clips(board / CLIPS_FOLDER)
    assert (clip.suite, clip.submission, clip.task, clip.goals, clip.steps, clip.fps) == (
        "page", "expert", "reach-v3", [0], CLIP_STEPS, 20)
    assert clip.first_success == clip.recorded_first_success == [54]  # the evaluation's own episode, step for step
    with av.open(str(board / CLIPS_FOLDER / clip.video)) as container:
        stream = container.streams.video[0]
        assert (stream.codec_context.name, stream.average_rate) == ("h264", 20)
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
    assert len(frames) == 1 + CLIP_STEPS // 4 and {f.shape for f in frames} == {(128, 128, 3)}  # a frame every 4 steps
    top = np.array([f[:2].reshape(-1, 3).mean(0) for f in frames])
    assert ((top[:, 1] - top[:, 0] > 80) == [4 * i >= 54 for i in range(len(frames))]).all()  # green from success on
    assert 1_000 < (board / CLIPS_FOLDER / clip.video).stat().st_size < 50_000
    assert f'<video src="{CLIPS_FOLDER}/{clip.video}"' in (board / PAGE).read_text()


def test_the_distance_to_the_expert_is_zero_for_the_expert_and_far_for_random(board):
    import re

    page = (board / PAGE).read_text().split("<h3>Distance to the expert&#x27;s states (W1, cm)</h3>")[1]
    rows = re.findall(r'<tr><td data-sort="([^"]*)">.*?</td><td data-sort="[^"]*">[^<]*</td>'
                      r'<td data-sort="([^"]*)">([^<]*)</td>', page.split("</table>")[0])
    distances = {name: (float(key), text) for name, key, text in rows}
    assert distances["expert"] == (0.0, "0.00 (1)")  # 0 by construction: the same states, step for step
    assert distances["random"][0] > 5 and set(distances) == {"expert", "random", "walker"}


def test_a_clip_is_only_rendered_from_the_policy_its_result_records(board, tmp_path):
    results = board.parent / "results"
    copy = tmp_path / "random" / "reach-v3"
    shutil.copytree(results / "page" / "random" / "reach-v3", copy)
    with pytest.raises(ValueError, match=r"a clip is written as \.mp4"):
        render_clip(copy / "seed-0.json", tmp_path / "clip.gif")
    with pytest.raises(ValueError, match="--goals must be 1 to 3"):
        render_clip(copy / "seed-0.json", tmp_path / "clip.mp4", goals=4)
    policy = next((copy / "seed-0.policy").iterdir())
    policy.write_bytes(policy.read_bytes() + b" ")
    with pytest.raises(ProtocolError, match="sha256 differs"):
        render_clip(copy / "seed-0.json", tmp_path / "clip.mp4")
    assert not list(tmp_path.glob("clip.*"))


def test_a_clip_of_a_cell_trained_again_or_removed_since_is_refused(board, tmp_path):
    results, board_copy = tmp_path / "results", tmp_path / "board"
    shutil.copytree(board.parent / "results", results)
    shutil.copytree(board, board_copy)
    expert = results / "page" / "expert" / "reach-v3" / "seed-0.json"
    record = json.loads(expert.read_text())
    [name] = record["checkpoint"]["files"]
    record["checkpoint"]["files"][name] = "0" * 64  # as a re-trained cell's result would record another policy
    expert.write_text(json.dumps(record))
    with pytest.raises(ValueError, match=r"expert-reach-v3\.json: shows another policy than .* records"):
        check_clips(load_clips(board_copy / CLIPS_FOLDER), results, board_copy / CLIPS_FOLDER)
    expert.unlink()
    before = {p: p.read_bytes() for p in board_copy.rglob("*") if p.is_file()}
    with pytest.raises(ValueError, match="its cell has no result"):
        build(results, board_copy / "README.md")
    assert {p: p.read_bytes() for p in board_copy.rglob("*") if p.is_file()} == before  # nothing written


@pytest.fixture(scope="module")
def browser() -> Iterator:
    """Headless Chromium that resolves no host name but 127.0.0.1 and logs every console message."""
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is in the dev extra: make test installs it")
    binary = next((b for b in map(shutil.which, ("chromium", "chromium-browser")) if b), None)
    driver = shutil.which("chromedriver")
    if binary is None or driver is None:
        pytest.skip(f"no chromium or chromedriver on PATH: install them with `{INSTALL}`")
    options = webdriver.ChromeOptions()
    options.binary_location = binary
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1280,1600",
                 "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    chrome = webdriver.Chrome(service=webdriver.ChromeService(driver), options=options)
    try:
        yield chrome
    finally:
        chrome.quit()


class _QuietHandler(SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:
        pass


@pytest.fixture(scope="module")
def served(board) -> Iterator[str]:
    """The board's folder as ``python -m http.server`` serves it, on a free port of 127.0.0.1."""
    with serve(partial(_QuietHandler, directory=str(board))) as address:
        yield f"{address}/{PAGE}"


def _open(browser, url: str) -> None:
    """Load ``url`` and wait until its images are decoded and every video can play its current frame."""
    from selenium.webdriver.support.ui import WebDriverWait

    browser.get(url)
    WebDriverWait(browser, 30).until(lambda b: b.execute_script(
        "return document.readyState === 'complete' && "
        "Array.from(document.images).every(i => i.complete) && "
        "Array.from(document.querySelectorAll('video')).every(v => v.readyState >= 2 || v.error)"))


def _media(browser) -> tuple[list[tuple[str, int]], list[tuple[str, int]]]:
    """(src, naturalWidth) of every image and (src, readyState) of every video."""
    return browser.execute_script(
        "return [Array.from(document.images).map(i => [i.getAttribute('src'), i.naturalWidth]),"
        "        Array.from(document.querySelectorAll('video')).map(v => [v.getAttribute('src'), v.readyState])]")


def _severe(browser) -> list[str]:
    return [entry["message"] for entry in browser.get_log("browser") if entry["level"] == "SEVERE"]


def _column(browser, table, index: int) -> list[str]:
    """The sort keys of one column of a table, top to bottom."""
    return [row.find_elements("tag name", "td")[index].get_attribute("data-sort")
            for row in table.find_elements("css selector", "tbody tr")]


@pytest.mark.timeout(240)
def test_the_page_in_a_browser(browser, board, served, tmp_path_factory, capsys):
    for url in (served, (board / PAGE).as_uri()):
        browser.get_log("browser")  # drop what an earlier page logged
        _open(browser, url)
        assert _severe(browser) == [], url
        images, videos = _media(browser)
        assert len(images) == len(list((board / "plots").glob("*.png"))) > 0
        assert [src for src, width in images if width == 0] == [], url
        assert len(videos) == 1 and [src for src, state in videos if state < 2] == [], url

    tables = browser.find_elements("css selector", "table.sortable")
    tracks = {track: next(t for t in tables if t.get_attribute("aria-label") == f"suite page, track {track}")
              for track in SUBMISSIONS}
    for track, names in SUBMISSIONS.items():
        assert sorted(_column(browser, tracks[track], 0)) == names

    ifo = tracks["ifo"]
    headers = ifo.find_elements("tag name", "th")
    ranked = _column(browser, ifo, 0)
    headers[0].click()  # by name, A to Z
    assert _column(browser, ifo, 0) == sorted(ranked)
    headers[0].click()  # Z to A
    assert _column(browser, ifo, 0) == sorted(ranked, reverse=True) != ranked
    assert headers[0].get_attribute("aria-sort") == "descending"
    task = next(i for i, h in enumerate(headers) if h.text == "reach-v3")
    headers[task].click()  # by success, best first
    rates = _column(browser, ifo, task)
    assert rates == sorted(rates, key=float, reverse=True) and _column(browser, ifo, 0)[0] == "expert"
    assert _severe(browser) == []

    shot = tmp_path_factory.getbasetemp() / "page.png"
    browser.set_window_size(1280, min(8000, browser.execute_script("return document.documentElement.scrollHeight")))
    assert browser.save_screenshot(str(shot)) and shot.stat().st_size > 10_000
    with capsys.disabled():
        print(f"\npage screenshot: {shot}")
