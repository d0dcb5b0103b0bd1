"""Initial states and derived parameters set from the command line and the Python API.

The RC circuit (tests/models/rc_input.bg, tau = 1 s) started at v0 relaxes to the input U as
v = U + (v0 - U) e^-t; runs at rtol 1e-10 / atol 1e-12, so 1e-7 relative is far above the
integration error.  The heat exchanger's oil store starts at q = m_oil c_oil T_oil0 (a thermal
C: q = C T), with T_oil0 a derived parameter (piecewise in the scenario switch).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

import bgc
from bgc import cli
from bgc.build import load_backend

ROOT = Path(__file__).resolve().parents[1]
RC = str(ROOT / "tests" / "models" / "rc_input.bg")
EXCHANGER = str(ROOT / "models" / "heat_exchanger.bg")
TIGHT = dict(rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("backend", ["python", "c"])
def test_an_initial_state_is_set_by_name(backend):
    model = bgc.load_compiled(bgc.compile_model(RC), backend)
    run = bgc.simulate(model, 1.5, initial={"capacitor.q": 1.5}, inputs={"u": 1.0}, **TIGHT)
    assert run["v"][0] == 3.0  # q / C
    assert run["v"][-1] == pytest.approx(1.0 + 2.0 * math.exp(-1.5), rel=1e-7)


def test_an_unknown_state_is_an_error_with_a_suggestion():
    model = load_backend(bgc.compile_model(RC), "python")
    with pytest.raises(bgc.BgcError, match=r"unknown state 'capacitor\.p'; did you mean 'capacitor\.q'\?"):
        bgc.simulate(model, 1.0, initial={"capacitor.p": 1.0})


def test_simulate_command_sets_initial_states(capsys):
    assert cli.main(["simulate", RC, "--t-end", "1.5", "--init", "capacitor.q=1.5", "--vars", "v",
                     "--rtol", "1e-10", "--atol", "1e-12"]) == 0
    v = float(capsys.readouterr().out.splitlines()[1].split()[1])
    assert v == pytest.approx(1.0 + 2.0 * math.exp(-1.5), rel=1e-7)
    assert cli.main(["simulate", RC, "--t-end", "1", "--init", "q=1"]) == 2
    assert "bgc: error: unknown state 'q'" in capsys.readouterr().err


def _oil_q0(system, **values) -> float:
    module = load_backend(system, "python")
    p = module.default_parameters()
    for name, value in values.items():
        p[module.PARAMETER_NAMES.index(name)] = value
    return float(module.x0(p)[module.STATE_NAMES.index("oil.store.q")])


def test_a_derived_parameter_made_tunable_keeps_its_value_and_can_be_set():
    system = bgc.compile_model(EXCHANGER, tunable=["T_oil0"])
    assert "T_oil0" in [p.name for p in system.parameters]
    assert "T_oil0" not in [c.target.name for c in system.constants]
    assert "oil.T0" in [c.target.name for c in system.constants]  # still derived, now from the tunable T_oil0
    m_c = 75 * 1600  # m_oil c_oil of the model
    assert _oil_q0(system) == pytest.approx(m_c * 33.8, rel=1e-15)  # the uncontrolled scenario's 33.8 C
    assert _oil_q0(system, T_oil0=40.0) == pytest.approx(m_c * 40.0, rel=1e-15)


def test_setting_a_derived_parameter_of_a_compiled_model_says_what_it_is_derived_from():
    module = load_backend(bgc.compile_model(EXCHANGER), "python")
    with pytest.raises(bgc.BgcError, match=r"'T_oil0' is a derived parameter, T_oil0 = Piecewise\(\(168/5, "
                                           r"Eq\(controlled, 1\)\), \(169/5, True\)\): .*tunable=\['T_oil0'\]"):
        bgc.simulate(module, 1.0, parameters={"T_oil0": 40.0})


def test_simulate_file_and_the_command_line_set_a_derived_parameter():
    run = bgc.simulate_file(EXCHANGER, 1.0, parameters={"T_oil0": 40.0}, points=3)
    assert run["oil.store.q"][0] == pytest.approx(75 * 1600 * 40.0, rel=1e-15)
    assert cli.main(["simulate", EXCHANGER, "--t-end", "1", "--set", "T_oil0=40", "--points", "3"]) == 0


def test_an_unknown_name_for_make_tunable_is_an_error():
    with pytest.raises(bgc.BgcError, match=r"unknown parameter 'T_oil'; did you mean 'T_oil0'\?"):
        bgc.compile_model(EXCHANGER, tunable=["T_oil"])
