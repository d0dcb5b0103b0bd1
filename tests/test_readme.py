"""The README stays true: its chapter summary is the generated one, and it starts with the two commands."""

from __future__ import annotations

from pathlib import Path

from tools.chapter import update_readme

ROOT = Path(__file__).resolve().parents[1]


def test_chapter_summary_in_readme_is_generated_from_the_results_table():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    results = (ROOT / "docs" / "chapter-results.md").read_text(encoding="utf-8")
    assert update_readme(readme, results) == readme, 'run "make chapter" to refresh the README summary'
    assert readme.count("| 12.") >= 26  # the case list and the summary both name all 13 cases


def test_readme_shows_the_two_commands_first():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    first_block = readme.split("```sh", 1)[1].split("```", 1)[0]
    assert [line.split()[1] for line in first_block.strip().splitlines()] == ["demo", "test"]


def test_speed_headlines_in_readme_are_the_committed_benchmark_results():
    import json

    from benchmarks.harness import update_readme as update_headlines

    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    results = json.loads((ROOT / "benchmarks" / "results.json").read_text(encoding="utf-8"))
    assert not results["quick"], "benchmarks/results.json must come from a full `make bench`"
    from benchmarks.run import SECTIONS

    assert [s["name"] for s in results["sections"]] == list(SECTIONS)  # every section, in order
    assert update_headlines(readme, results) == readme, 'run "make bench" to refresh the README headlines'
