"""The compile-time benchmark section (benchmarks/compile_scaling.py) runs and reports real structure.

Quick mode: tiny sizes, one run each, so the numbers mean nothing and nothing here asserts a
time; what is checked is that every family and size was measured stage by stage, that cc and
the Python import ran, that the exponents are numbers, and that the results files are written.
"""

from __future__ import annotations

import json
import math

import pytest

from benchmarks import compile_scaling
from benchmarks.harness import Config, write_results


@pytest.fixture(scope="module")
def section(tmp_path_factory):
    return compile_scaling.run(Config(quick=True, work=tmp_path_factory.mktemp("bench")))


def test_each_family_compiles_and_has_a_row_per_size_with_stage_times(section):
    sizes = Config(quick=True).sizes(compile_scaling.SIZES)
    for family in compile_scaling.FAMILIES:
        table = next(t for t in section.tables if t.title.startswith(f"Compile time: {family} "))
        assert [row["n"] for row in table.data] == list(sizes)
        assert [row["states"] for row in table.data] == [(2 * n if family == "chain" else n) for n in sizes]
        assert len(table.rows) == len(sizes) and all(len(r) == len(table.columns) for r in table.rows)
        for row in table.data:
            stages = [row[key] for key, _ in compile_scaling.STAGES]
            assert all(t > 0 for t in stages)
            assert row["total"] == pytest.approx(sum(stages))
            assert row["cc"] > 0 and row["py_import"] > 0 and row["peak_rss_mib"] > row["baseline_rss_mib"] * 0.5


def test_exponents_are_finite_numbers(section):
    table = next(t for t in section.tables if t.title.startswith("Fitted scaling exponents"))
    assert [row["family"] for row in table.data] == list(compile_scaling.FAMILIES)
    for row in table.data:
        assert all(math.isfinite(row[key]) for key in ("total", "load", "equations", "cc"))


def test_headlines_profile_and_result_files(section, tmp_path):
    assert section.name == "compile"
    assert any(key.startswith("scaling exponent (chain)") for key in section.headlines)
    profile = next(t for t in section.tables if t.title.startswith("Where the compile time goes"))
    assert profile.rows and all(entry["tottime"] >= 0 for entry in profile.data)
    md, js = write_results([section], tmp_path, Config(quick=True))
    assert "Compile time: chain" in md.read_text()
    assert json.loads(js.read_text())["sections"][0]["name"] == "compile"


def test_the_loops_section_measures_both_families_and_the_torn_block(tmp_path):
    """The algebraic-loop section (benchmarks/loops.py) in quick mode: every family and size is
    measured stage by stage, the exponents are numbers, the torn and the symbolic rhs agreed before
    they were timed (the section raises otherwise), and the headlines name the targets."""
    import math

    from benchmarks import loops

    section = loops.run(Config(quick=True, work=tmp_path))
    for family, sizes in loops.QUICK.items():
        table = next(t for t in section.tables if t.title.startswith(f"Compile time: {family} "))
        assert [row["n"] for row in table.data] == list(sizes)
        assert all(row["total"] > 0 and row["cpu"] > 0 and row["elements"] > 0 for row in table.data)
    exponents = next(t for t in section.tables if t.title.startswith("Fitted scaling exponents of the loop"))
    assert all(math.isfinite(row["total"]) for row in exponents.data)
    runtime = next(t for t in section.tables if t.title.startswith("Run time of a torn loop"))
    assert [row["stages"] for row in runtime.data] == list(loops.RUNTIME_STAGES)
    assert all(row["c_torn"] > 0 and row["py_symbolic"] > 0 for row in runtime.data)
    assert "torn / symbolic loop rhs (ladder, C)" in section.headlines
    assert any(key.startswith("scaling exponent (grid)") for key in section.headlines)


def test_the_stiff_family_has_the_stiffness_ratio_it_is_named_for(tmp_path):
    """benchmarks/stiff.py: the damping of the chain gives extreme eigenvalues of its Jacobian 1e6
    apart (within a factor 1.5: the formula takes the modes' leading terms), and the span is three
    of the slowest time constants; the agreement gate is relative to each state's largest value."""
    import numpy

    from benchmarks import stiff

    _, py, module = stiff._models(10, tmp_path)
    assert module.is_file()
    *_, stiffness, t_end = stiff._setting(py, {"d": stiff.stiff_damping(10)})
    assert stiff.STIFFNESS / 1.5 < stiffness < 1.5 * stiff.STIFFNESS
    assert 1e3 < t_end < 1e4  # 3 / 1.4e-3 s
    reference = numpy.array([[1.0, 100.0], [2.0, -200.0]])
    assert stiff._agreement(reference, reference + [[0.0, 2.0], [0.0, 0.0]]) == pytest.approx(0.01)
