"""The implicit native method, RODAS4 (``method="rodas4"``): stiff models in the C runtime.

RODAS4 is the L-stable Rosenbrock method of Hairer & Wanner in the integrator the runtime shares
with the standalone driver and the FMU (``c/integrator.c.j2``), with the model's analytic Jacobian
and the states in band order (``bgc.codegen.banded``).  What is checked, and with which tolerances:

- a mass-spring-damper with eigenvalues -1 and -1e6 (``tests/models/stiff/stiff_msd.bg``) against
  its closed form: RODAS4 at rtol 1e-8 stays within 5e-8 of it (measured 4e-9: the fast mode is
  damped, so the local errors do not accumulate beyond a few tolerances);
- dopri5 uses up its default budget of 1e6 steps on that model (its step is held at its stability
  limit, 3.3e-6 s, for 5 s), with a message that names the stiffness; rodas4 needs about 100;
- chains of 60 and 150 cells (120 and 300 states, a banded LU of bandwidth 1 in reverse
  Cuthill-McKee order; the larger with its Jacobian by grouped differences) agree with dopri5 to
  1e-6 of each variable's largest magnitude (both at rtol 1e-10: their difference is their two
  global errors, far below that);
- chapter rows computed from runs (``tools.chapter``), with each row's own tolerance;
- a singular iteration matrix fails the run with a message; a step that is singular once retries;
- the band order: a chain becomes banded, an unknown sparsity stays dense.
Events on rodas4 are checked with the other backends in tests/test_events.py, the driver's and the
FMU's rodas4 in tests/test_c_driver.py and tests/test_fmi.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import bgc
from benchmarks.families import chain
from bgc import contract
from bgc.build import load_backend
from bgc.codegen.banded import band_order
from bgc.inputs import InputSignals
from bgc.simulate import DEFAULT_MAX_STEPS, SimulationError
from tools import chapter

ROOT = Path(__file__).resolve().parents[1]
STIFF = ROOT / "tests" / "models" / "stiff"
M, D, K, F = 1e-6, 1.0, 1.0, 1.0  # stiff_msd.bg: m x'' + d x' + k x = F, x(0) = x'(0) = 0


def closed_form(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The spring's q and the mass's p of stiff_msd.bg (two real eigenvalues, about -1 and -1e6)."""
    fast, slow = sorted(np.roots([M, D, K]).real)
    q = F / K * (1 + (fast * np.exp(slow * t) - slow * np.exp(fast * t)) / (slow - fast))
    v = F / K * slow * fast * (np.exp(slow * t) - np.exp(fast * t)) / (slow - fast)
    return q, M * v


@pytest.fixture(scope="module")
def msd(tmp_path_factory):
    return load_backend(bgc.compile_model(str(STIFF / "stiff_msd.bg")), "c", cache_dir=tmp_path_factory.mktemp("msd"))


def _counts(model, t_end: float, method: str, rtol: float, atol: float) -> tuple[int, str, tuple[int, ...]]:
    """A run of the runtime without rows: its status, message and counts."""
    p = model.default_parameters()
    tables = InputSignals(model, None, p).tables()
    return model.run(0.0, t_end, model.x0(p), p, model.initial_modes(), rtol, atol, np.array([0.0, t_end]), tables,
                     lambda *row: False, lambda *event: False, method=method, max_steps=DEFAULT_MAX_STEPS)


def test_the_native_methods_are_defined_once():
    assert [m.name for m in contract.NATIVE_METHODS] == ["dopri5", "rodas4"]
    assert contract.native_method("native") == contract.native_method("dopri5") == 0
    assert contract.native_method("rodas4") == 1
    with pytest.raises(ValueError, match="native methods: dopri5, rodas4"):
        contract.native_method("RODAS4")


def test_rodas4_matches_the_closed_form_of_a_stiff_mass_spring_damper(msd):
    run = bgc.simulate(msd, 5.0, method="rodas4", rtol=1e-8, atol=1e-10, points=501)
    q, p = closed_form(run.t)
    assert np.abs(run["spring.q"] - q).max() <= 5e-8
    assert np.abs(run["mass.p"] / M - p / M).max() <= 5e-8  # the velocity, 1 m/s at most


def test_dopri5_gives_up_on_it_within_its_step_budget_and_rodas4_finishes(msd):
    with pytest.raises(SimulationError, match=r"dopri5 used up its budget of 1000000 steps at t = .* too stiff for an "
                                              r"explicit method.*method rodas4 is implicit") as failure:
        bgc.simulate(msd, 5.0, method="native", rtol=1e-8, atol=1e-10)
    assert 2.0 < failure.value.partial.t[-1] < 5.0  # about 3.3 s: 1e6 steps at the stability limit 3.3e-6 s
    status, message, counts = _counts(msd, 5.0, "rodas4", 1e-8, 1e-10)
    assert (status, message) == (0, "")
    assert counts[0] + counts[1] < 500  # steps and rejected steps: 110 measured


def test_the_budget_is_an_option_and_zero_is_none(msd):
    with pytest.raises(SimulationError, match="rodas4 used up its budget of 10 steps"):
        bgc.simulate(msd, 5.0, method="rodas4", max_steps=10)
    with pytest.raises(SimulationError, match="max_steps must be a whole number >= 0"):
        bgc.simulate(msd, 5.0, method="rodas4", max_steps=-1)
    run = bgc.simulate(msd, 1e-3, method="dopri5", max_steps=0, points=3)  # 300 steps, no budget
    assert run["spring.q"][-1] == pytest.approx(closed_form(np.array([1e-3]))[0][0], rel=1e-6)


def test_the_python_backend_cannot_run_a_native_method(tmp_path):
    python = load_backend(bgc.compile_model(str(STIFF / "stiff_msd.bg")), "python", cache_dir=tmp_path)
    with pytest.raises(SimulationError, match="method 'rodas4' runs in the C backend's runtime"):
        bgc.simulate(python, 1.0, method="rodas4")


@pytest.mark.parametrize("cells", [60, 150])
def test_a_long_chain_is_banded_and_rodas4_agrees_with_dopri5(cells, tmp_path):
    """60 cells: the analytic Jacobian into a band LU; 150 cells (300 states, more than the integrator's
    BGC_RODAS_GROUPED = 256): the Jacobian by grouped central differences of the rhs, in band storage."""
    path = tmp_path / f"chain_{cells}.bg"
    path.write_text(chain(cells), encoding="utf-8")
    model = load_backend(bgc.compile_model(str(path)), "c", cache_dir=tmp_path)
    band = band_order(len(model.STATE_NAMES), model.JACOBIAN_SPARSITY)
    assert band.banded and band.lower + band.upper <= 4 and sorted(band.order) == list(range(2 * cells))
    implicit = bgc.simulate(model, 20.0, method="rodas4", rtol=1e-10, atol=1e-12, points=201)
    explicit = bgc.simulate(model, 20.0, method="dopri5", rtol=1e-10, atol=1e-12, points=201)
    for k, name in enumerate(model.STATE_NAMES):
        scale = np.abs(explicit.x[:, k]).max()
        assert np.abs(implicit.x[:, k] - explicit.x[:, k]).max() <= 1e-6 * scale, name


def test_the_band_order_is_dense_without_a_sparsity_or_for_a_full_pattern():
    assert not band_order(30, None).banded
    assert band_order(30, None).lower == 29
    full = [(i, j) for i in range(30) for j in range(30)]
    assert band_order(30, full) == band_order(30, None)
    shuffled = [(7 * i % 31, 7 * j % 31) for i in range(31) for j in (i - 1, i, i + 1) if 0 <= j < 31]
    assert band_order(31, shuffled).lower == 1 == band_order(31, shuffled).upper  # a tridiagonal, found again


#: chapter sections whose run-based rows are recomputed with rodas4 (the FMU tests' choice of
#: sections: the shunt motor, the clutch with its event, the buck converter's PWM, the tanks)
SECTIONS = ("12.2", "12.6", "12.8", "12.10", "12.12")
ROWS = [check for check in chapter.CHECKS if check.section in SECTIONS and not check.not_reproduced
        and "compiled rhs" not in check.how and "backend's Jacobian" not in check.how]


@pytest.fixture(scope="module")
def rodas4_chapter():
    """The chapter's scenarios run with rodas4 in the C runtime, as the kind 'rodas4'."""
    chapter.SIMULATORS["rodas4"] = lambda model, t_end, params, points: bgc.simulate(
        chapter.backend(model, "c"), t_end, parameters=params, method="rodas4", rtol=1e-10, atol=1e-12, points=points)
    yield
    chapter.SIMULATORS.pop("rodas4", None)


@pytest.mark.parametrize("check", ROWS, ids=lambda c: f"{c.section}:{c.quantity}")
def test_chapter_rows_through_rodas4(rodas4_chapter, check):
    value = check.value("rodas4")
    assert check.passes(value), (f"{check.quantity}: rodas4 gives {value!r}; the {check.reference} value "
                                 f"{check.target!r}, {check.kind} error {check.error(value):.3g} > {check.tolerance:g}")


def test_a_singular_iteration_matrix_fails_with_a_message(tmp_path):
    model = load_backend(bgc.compile_model(str(STIFF / "singular.bg")), "c", cache_dir=tmp_path)
    with pytest.raises(SimulationError, match=r"rodas4: the iteration matrix I/\(h\*gamma\) - J is singular at t = 0 "
                                              r"\(h = 7.72e-10, the last of 5 tries with smaller steps\): no pivot in "
                                              r"the column of c4.q"):
        bgc.simulate(model, 1.0, method="rodas4")


def test_a_step_singular_once_retries_smaller(tmp_path):
    """Only lambda_0 = 4e6: singular at the first step (1e-6 s), regular at 1/6 of it; q stays at 1."""
    text = (STIFF / "singular.bg").read_text(encoding="utf-8")
    kept = [line for line in text.splitlines() if not any(f"{k} " in line for k in ("e1", "e2", "e3", "e4"))
            and not any(f"j{k};" in line or f"j{k} " in line for k in (1, 2, 3, 4))]
    path = tmp_path / "singular_once.bg"
    path.write_text("\n".join(kept) + "\n", encoding="utf-8")
    model = load_backend(bgc.compile_model(str(path)), "c", cache_dir=tmp_path)
    assert model.STATE_NAMES == ("c0.q",)
    run = bgc.simulate(model, 1e-6, method="rodas4", points=3)
    np.testing.assert_array_equal(run["c0.q"], 1.0)  # an equilibrium: every stage is zero
