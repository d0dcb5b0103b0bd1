"""Smoke runs of the generated-code speed benchmarks (benchmarks/rhs_speed.py, benchmarks/end_to_end.py).

Quick mode: tiny chains, short spans, one repeat.  The numbers are not meaningful and nothing here
asserts a time; what is checked is the structure ``make bench`` relies on: every row present, every
equality check passed before its time was taken, times positive, a failed check reported and not
timed.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from benchmarks import end_to_end, rhs_speed
from benchmarks.harness import Config


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    return Config(quick=True, work=tmp_path_factory.mktemp("bench"))


def test_rhs_section_checks_then_times_every_size(config):
    section = rhs_speed.run(config)
    assert section.name == "rhs"
    c_table, python_table = section.tables
    for table in (c_table, python_table):
        assert [row["n"] for row in table.data] == [3, 5]
        assert [row["states"] for row in table.data] == [6, 10]
        assert all(len(cells) == len(table.columns) for cells in table.rows)
    for row in c_table.data:
        assert row["check_passed"] and row["max_relative_difference"] <= rhs_speed.TOLERANCE
        assert row["generated_seconds"] > 0 and row["hand_seconds"] > 0
        assert row["ratio"] > 0 and row["target"] == rhs_speed.C_TARGET and row["met"] == (row["ratio"] <= 1.3)
    for row in python_table.data:
        assert row["check_passed"]
        assert set(row["max_relative_difference"]) == {"generated", "vectorized", "lambdify", "numpy"}
        assert max(row["max_relative_difference"].values()) <= rhs_speed.TOLERANCE
        assert all(row[f"{name}_seconds"] > 0 for name in ("generated", "vectorized", "lambdify", "numpy"))
    assert set(section.headlines) == {"rhs C generated/hand (chain 5)",
                                      "rhs Python generated vs lambdify / numpy (chain 5)"}
    assert "### Generated C" in section.markdown()


def test_rhs_chain_is_cached_by_size(config):
    first = rhs_speed._chain(3, config.work)
    again = rhs_speed._chain(3, config.work)
    assert again.directory == first.directory and again.compile_seconds == 0.0  # the second from the cache
    states, parameters, expressions = again.expressions()
    assert len(states) == len(expressions) == 6 and [str(p) for p in parameters] == ["m", "k", "d", "F"]


def test_numpy_chain_by_hand_matches_the_generated_rhs(config):
    built = rhs_speed._chain(5, config.work)
    module = built.module()
    p, modes = module.default_parameters(), module.initial_modes()
    x = np.random.default_rng(1).standard_normal(10)
    u = module.default_inputs(0.0, p)
    np.testing.assert_allclose(rhs_speed.chain_rhs_numpy(0.0, x, p, modes), module.rhs(0.0, x, u, p, modes),
                               rtol=1e-13, atol=1e-13)


def test_simulation_section_checks_every_model_then_times_it(config):
    section = end_to_end.run(config)
    assert section.name == "simulation"
    (table,) = section.tables
    assert [row["model"] for row in table.data] == ["shunt_motor", "three_tank", "buck_converter", "quarter_vehicle",
                                                    "heat_exchanger"]
    for row in table.data:
        assert row["check_passed"], row
        for name in ("native", "bgc", "driver"):
            check = row["checks"][name]
            assert check["passed"] and check["state_difference"] <= end_to_end.AGREEMENT
        assert all(row[f"{name}_seconds"] > 0 for name in ("native", "bgc", "driver", "hand"))
        assert row["native_over_hand"] > 0 and row["bgc_over_hand"] > 0 and row["driver_over_hand"] > 0
    vehicle = table.data[3]
    assert vehicle["checks"]["bgc"]["event_difference"] <= end_to_end.EVENT_AGREEMENT  # the first breakaway
    assert vehicle["checks"]["native"]["event_difference"] <= end_to_end.EVENT_AGREEMENT
    assert set(section.headlines) == {"simulation bgc native / scipy hand (median over models)",
                                      "simulation bgc C / scipy hand (median over models)",
                                      "simulation C driver / scipy hand (median over models)"}


def test_a_model_that_does_not_agree_is_reported_failed_and_not_timed(config, monkeypatch):
    def wrong(parameters, t_end, grid):
        run = end_to_end.buck_converter(parameters, t_end, grid)
        return end_to_end.HandRun(run.x * 1.01, run.mode_changes)

    case = replace(end_to_end.CASES[2], hand=wrong)
    monkeypatch.setattr(end_to_end, "CASES", (case,))
    timed = []
    monkeypatch.setattr(end_to_end, "median_time", lambda fn, repeats, number=1: timed.append(fn) or 1.0)
    (table,) = end_to_end.run(config).tables
    (row,) = table.data
    assert not row["check_passed"] and not row["checks"]["native"]["passed"] and not row["checks"]["bgc"]["passed"]
    assert table.rows[0][2].startswith("failed: bgc native") and table.rows[0][3] == "not timed"
    assert timed == [] and not math.isnan(row["checks"]["native"]["state_difference"])
