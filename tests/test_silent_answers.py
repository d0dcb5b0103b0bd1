"""Cases that once compiled cleanly and simulated to wrong physics, with their correct values.

Each model is small enough for a closed form; the runs use rtol 1e-10, so the tolerances below
(1e-7 relative) are far above the integration error and far below any sign or factor mistake.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from bgc.build import load_backend
from bgc.pipeline import compile_file
from bgc.simulate import simulate

MODELS = Path(__file__).resolve().parent / "models" / "silent"
BACKENDS = ["python", "c"]
RTOL = 1e-7  # integration at rtol 1e-10; a sign error would be off by a factor e^2


def run(path: Path, backend: str, t_end: float, **options):
    """Compile ``path`` and simulate it on ``backend`` to ``t_end``."""
    system = compile_file(str(path))
    return system, simulate(load_backend(system, backend), t_end, rtol=1e-10, atol=1e-12, **options)


# ---- one-ports whose bond points out of them ---------------------------------------------------

DIRECTIONS = sorted(p.stem for p in MODELS.glob("[CI]_*_R_*.bg"))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", DIRECTIONS)
def test_a_storage_discharges_into_a_resistor_whatever_the_bond_directions(name, backend):
    """q' = -q/(RC) (or p' = -p R/I) with R = C = I = 1: the energy variable is exp(-t)."""
    system, result = run(MODELS / f"{name}.bg", backend, 1.0)
    energy = system.states[0].name
    decay = math.exp(-1.0)
    assert result[energy][-1] == pytest.approx(decay, rel=RTOL)
    own, rate = ("e_s", "f_s") if name.startswith("C") else ("f_s", "e_s")
    assert result[own][-1] == pytest.approx(decay, rel=RTOL)  # e = q/C of a C, f = p/I of an I
    assert result[rate][-1] == pytest.approx(-decay, rel=RTOL)  # q' = f (flow into the C), p' = e
    e_r, f_r = result["e_r"][-1], result["f_r"][-1]
    assert e_r == pytest.approx(f_r, rel=RTOL)  # e = R f in the resistor's own variables
    assert e_r * f_r == pytest.approx(decay**2, rel=RTOL)  # the power it takes is positive


# ---- elements named like bonds: a located error (tests/errors/element_named_like_a_bond.bg) -----


# ---- the rate of an input in derivative causality ----------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_capacitor_in_derivative_causality_takes_the_rate_of_its_input(backend):
    """i = C du/dt = 2 cos(t); z = integral of i = 2 sin(t)."""
    system, result = run(MODELS / "input_rate.bg", backend, 1.0)
    assert [i.name for i in system.inputs] == ["u", "der(u)"]
    assert result["i"][-1] == pytest.approx(2 * math.cos(1.0), rel=RTOL)
    assert result["z"][-1] == pytest.approx(2 * math.sin(1.0), rel=RTOL)


# ---- initial values of dependent storage elements ----------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("order", ["m1_first", "m2_first"])
def test_an_init_on_a_dependent_mass_conserves_momentum_whatever_the_declaration_order(order, backend):
    system, result = run(MODELS / f"dependent_init_{order}.bg", backend, 1.0)
    assert len(system.states) == 1
    dependent = "m2" if order == "m1_first" else "m1"  # SCAP keeps the first-declared mass
    assert any(f"I element '{dependent}' is dependent" in d for d in system.decisions)
    for name in ("v", "v2"):
        assert result[name][0] == pytest.approx(0.75, rel=RTOL)  # (0 + 3) / (1 + 3)
        assert result[name][-1] == pytest.approx(1.0, rel=RTOL)  # + F t / (m1 + m2)


# ---- linearisation without states ---------------------------------------------------------------


def test_linearize_without_states_gives_empty_matrices_and_the_feedthrough():
    from bgc.analysis import linearize, transfer_function

    system = compile_file(str(MODELS / "static_gain.bg"))
    assert system.states == ()
    lin = linearize(system, ["u", "der(u)"], ["i"], at={})
    assert lin.A.shape == (0, 0) and lin.B.shape == (0, 2) and lin.C.shape == (1, 0)
    assert lin.D.tolist() == [[0.0, 2.0]]  # i = Cap der(u): no direct dependence on u itself
    assert transfer_function(lin, "der(u)", "i").gain == pytest.approx(2.0, rel=1e-12)
    assert transfer_function(lin, "u", "i").gain == 0.0


def test_an_init_that_cannot_hold_is_a_located_error():
    """A C driven directly by an Se has no state: its init would be dropped without a word."""
    import subprocess
    import sys

    path = MODELS / "init_without_effect.bg"
    result = subprocess.run([sys.executable, "-m", "bgc", "equations", str(path)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.splitlines()[:3] == [
        f"{path}:7:3: error: init c.q has no effect: C element 'c' is in derivative causality and its charge "
        "follows from the sources alone, with no state to start from it",
        " 7 |   init c.q = 5",
        "   |   ^^^^^^^^^^^^",
    ]
