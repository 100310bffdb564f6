"""Recipe cards: the shipped cards are the suites' demonstrations, rebuild byte for byte, and a card that does not
match what the converter makes is refused with nothing left behind."""

from __future__ import annotations

from dataclasses import asdict, fields

from _checks import assert_refused, assert_sound
from ifobench.cli import main
from ifobench.data.download import CARDS_DIR, RECIPE_FIELDS, cards
from ifobench.data.provenance import sha256_file

SMOKE = "smoke-reach-v3"


def test_recipe_fields_are_those_of_the_scripted_converter():
    from ifobench.converters.scripted import ScriptedRecipe

    assert list(RECIPE_FIELDS) == [f.name for f in fields(ScriptedRecipe)]


def test_shipped_cards_are_the_suites_demonstrations(capsys):
    """One card for the smoke suite's ifo-track demos, one per task of the cpu suite."""
    from ifobench.harness.runner import demo_recipe
    from ifobench.harness.suite import load_suite

    found = cards(CARDS_DIR)
    for suite_name in ("smoke", "cpu"):
        suite = load_suite(suite_name)
        for task in suite.tasks:
            card = found[f"{suite_name}-{task}"]
            assert card.kind == "recipe"
            assert card.recipe == {**asdict(demo_recipe(suite, task, with_actions=False)), "tasks": [task]}
    assert main(["datasets", "list"]) == 0
    listed = capsys.readouterr().out
    assert all(name in listed for name in found)


def test_smoke_card_rebuilds_byte_for_byte(tmp_path, capsys):
    card = cards(CARDS_DIR)[SMOKE]
    out = tmp_path / "smoke"
    assert main(["datasets", "build", SMOKE, "--out", str(out)]) == 0
    assert f"sha256 of all {len(card.files)} files match the card" in capsys.readouterr().out
    assert {p.relative_to(out).as_posix(): sha256_file(p) for p in out.rglob("*") if p.is_file()} == card.files
    assert sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) == card.size
    assert_sound(out)
    assert not [p for p in tmp_path.iterdir() if p.name != "smoke"]


def test_tampered_card_is_refused(tmp_path, capsys):
    card = cards(CARDS_DIR)[SMOKE]
    folder = tmp_path / "cards"
    folder.mkdir()
    name = "data/chunk-000/file-000.parquet"
    (folder / card.path.name).write_text(card.path.read_text().replace(card.files[name], "0" * 64))
    out = tmp_path / "smoke"
    assert_refused(["datasets", "build", SMOKE, "--cards", str(folder), "--out", str(out)], out, capsys,
                   str(folder / card.path.name), f"file '{name}'", "differs from the card's " + "0" * 64)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cards"]


def test_download_and_build_each_refuse_the_other_kind(tmp_path, capsys):
    out = tmp_path / "out"
    assert_refused(["datasets", "download", SMOKE, "--out", str(out)], out, capsys,
                   f"run `ifobench datasets build {SMOKE}`")
    folder = tmp_path / "cards"
    folder.mkdir()
    (folder / "tiny.toml").write_text('name = "tiny"\ndescription = "d"\nlicense = "MIT"\nsize = 1\n[source]\n'
                                      f'kind = "url"\nurl = "http://127.0.0.1:9/tiny.tar.gz"\nsha256 = "{"0" * 64}"\n')
    assert_refused(["datasets", "build", "tiny", "--cards", str(folder), "--out", str(out)], out, capsys,
                   "run `ifobench datasets download tiny`")



def test_a_cell_trains_on_the_published_demonstrations(tmp_path):
    """The runner checks its cached demos against the card that publishes them and records the card's name;
    a cache that no longer matches is refused, naming the card and the file."""
    import pytest

    from ifobench.data import DatasetError
    from ifobench.harness.runner import run_cell
    from ifobench.harness.submission import load_submission
    from ifobench.harness.suite import load_suite

    submission, suite = load_submission(CARDS_DIR.parent / "baselines" / "random"), load_suite("smoke")
    record = run_cell(submission, suite, "reach-v3", 0, results_dir=tmp_path / "res", cache=tmp_path / "cache")
    assert record["dataset"]["card"] == SMOKE
    (cached,) = [p for p in (tmp_path / "cache" / "ifo").iterdir() if p.is_dir()]  # the random reference reads no actions
    stats = cached / "meta" / "stats.json"
    stats.write_text(stats.read_text().replace("[", "[ ", 1))
    with pytest.raises(DatasetError, match=rf"{SMOKE}.toml: file 'meta/stats.json'.*differ from the published ones"):
        run_cell(submission, suite, "reach-v3", 0, results_dir=tmp_path / "res2", cache=tmp_path / "cache")
