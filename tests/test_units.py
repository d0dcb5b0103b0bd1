"""Units: pint as the unit algebra, and dimensional inference and checking of whole models.

The error messages of mis-united models are exact-text goldens (``tests/errors/units_*.bg``, run
by ``tests/test_errors.py``).  Here: what a unit text means (pint's registry, through bgc's own
grammar); that the chapter models and the correctly united examples of ``tests/units/`` check
clean, with the domain of every bond; what is inferred where the model leaves a unit open and
what is not; the units handed to the equation system; ``bgc check --units`` and
``--strict-units``.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections import Counter
from fractions import Fraction
from pathlib import Path

import pytest

import bgc
from bgc.diagnostics import BgcError, Severity
from bgc.dimensions import format_units, infer_units
from bgc.units import is_known_unit, parse_unit, suggest_unit, unit_problem

ROOT = Path(__file__).resolve().parent.parent
CHAPTER = sorted((ROOT / "models").glob("*.bg"))
UNITED = sorted((ROOT / "tests" / "units").glob("*.bg"))


def check(text: str, strict: bool = False):
    return infer_units(bgc.load_text(text, "m.bg"), strict=strict)


def dims(text: str) -> dict[str, Fraction]:
    return dict(parse_unit(text).dims)


def domains(report) -> dict[str, int]:
    """How many bond components of each domain ('?' for those left open)."""
    return dict(Counter(d or "?" for b in report.bonds for d in b.domains))


# ---- what a unit text means ----------------------------------------------------------------


def test_prefixed_and_derived_units_come_from_pint():
    assert dims("mH") == dims("H") == dims("V*s/A") == dims("kg*m^2/(A^2*s^2)")
    assert parse_unit("mH").factor == pytest.approx(1e-3, rel=1e-15)
    assert parse_unit("kOhm").factor == pytest.approx(1e3, rel=1e-15) and dims("kOhm") == dims("V/A")
    assert parse_unit("bar").factor == pytest.approx(1e5, rel=1e-15) and dims("bar") == dims("Pa")
    assert parse_unit("h").factor == 3600 and dims("m^3/h") == dims("m^3/s")


def test_customary_units_and_their_scales():
    rpm = parse_unit("rpm")
    assert dict(rpm.dims) == {"[time]": -1} and rpm.factor == pytest.approx(2 * math.pi / 60, rel=1e-12)
    assert parse_unit("percent").dimensionless and parse_unit("percent").factor == pytest.approx(0.01)
    assert parse_unit("%").factor == pytest.approx(0.01) and parse_unit("-").dimensionless
    assert parse_unit("deg").factor == pytest.approx(math.pi / 180, rel=1e-12) and parse_unit("rad").dimensionless


def test_degree_celsius_keeps_its_offset_alone_and_is_a_difference_in_a_product():
    celsius = parse_unit("degC")
    assert (celsius.factor, celsius.offset) == (1.0, pytest.approx(273.15))
    specific_heat = parse_unit("J/(kg*degC)")
    assert specific_heat.offset == 0 and specific_heat.dims == parse_unit("J/(kg*K)").dims


def test_roots_and_exponents_are_exact_fractions():
    assert dims("sqrt(kg*m)") == {"[mass]": Fraction(1, 2), "[length]": Fraction(1, 2)}
    assert dims("m^-1") == {"[length]": -1} and dims("1/s") == {"[time]": -1}


def test_unit_text_keeps_the_names_as_written():
    assert parse_unit("N*m*s/rad").text == "N*m*s/rad"
    assert parse_unit("J/(kg*K)").text == "J/(kg*K)"
    assert (parse_unit("N") * parse_unit("m") / parse_unit("s")).text == "N*m/s"
    assert (parse_unit("V") * parse_unit("s") / parse_unit("s")).text == "V"


def test_unknown_and_unusable_names():
    assert is_known_unit("Ohm") and is_known_unit("farad") and not is_known_unit("kgg")
    assert "logarithmic" in unit_problem("dB")
    assert (suggest_unit("kgg"), suggest_unit("Farad")) == ("kg", "F")


# ---- models that check clean ------------------------------------------------------------------

#: Bond components of each domain in every chapter model; the manipulator's embedding transformers
#: and rotation write the third components with literal 1s, which say nothing about units.
CHAPTER_DOMAINS = {
    "buck_converter": {"electrical": 7},
    "clutch": {"rotational": 11},
    "electronic_balance": {"electrical": 4, "translational": 6},
    "heat_exchanger": {"hydraulic, pseudo (mass flow)": 4, "thermal, pseudo": 13},
    "heated_tank": {"hydraulic, pseudo (mass flow)": 3, "thermal, pseudo": 6},
    "inverted_pendulum": {"rotational": 4, "translational": 11},
    "manipulator": {"?": 3, "rotational": 27, "translational": 6},
    "piezo_seismometer": {"electrical": 8, "translational": 7},
    "quarter_vehicle": {"translational": 16},
    "shunt_motor": {"electrical": 6, "rotational": 4},
    "three_tank": {"hydraulic": 14},
    "two_tank_fdi": {"hydraulic": 28},
    "unbalanced_rotor": {"electrical": 4, "rotational": 5, "translational": 11},
}


def test_every_chapter_model_is_listed():
    assert sorted(CHAPTER_DOMAINS) == [p.stem for p in CHAPTER]


@pytest.mark.parametrize("path", CHAPTER, ids=[p.stem for p in CHAPTER])
def test_chapter_model_checks_clean(path: Path):
    report = infer_units(bgc.load(str(path.relative_to(ROOT))), strict=True)
    assert domains(report) == CHAPTER_DOMAINS[path.stem]
    open_bonds = [w.message for w in report.warnings]
    expected = [f"the units of bond '{b}' are not determined: effort 3, flow 3" for b in ("b10", "b11", "b12")]
    assert open_bonds == (expected if path.stem == "manipulator" else [])


def test_heated_tank_uses_the_corrected_hydraulic_capacitance():
    """Borutzky prints C_h = A/rho (m^5/kg); the mass over the pressure is A/g (tests/errors has A/rho)."""
    report = infer_units(bgc.load("models/heated_tank.bg"))
    assert report.unit("C_h").dims == (parse_unit("kg") / parse_unit("Pa")).dims
    assert report.unit("fluid.q").text == "kg" and report.unit("heat.q").text == "J"


def test_library_parameters_take_the_units_of_what_they_connect():
    report = infer_units(bgc.load("models/heat_exchanger.bg"))
    assert report.unit("controller.K").text == "percent/K"
    assert report.unit("valve_lag.y").text == "kg/s"
    assert report.unit("controller.xi").dims == parse_unit("K").dims


#: The united copies of tests/peers and their bonds' domains.
UNITED_DOMAINS = {
    "bgt_duffing_united": {"translational": 3},
    "bgt_parallel_source_united": {"electrical": 3},
    "bgt_series_source_united": {"electrical": 3},
    "ctms_bus_suspension_united": {"translational": 13},
    "ctms_dc_motor_united": {"electrical": 4, "rotational": 3},
    "heated_tank_pseudo": {"hydraulic, pseudo (mass flow)": 3, "thermal, pseudo": 6},
    "interacting_tanks_si": {"hydraulic, pseudo (level)": 7},
    "msl_first_united": {"rotational": 10},
    "msl_oscillator_united": {"translational": 7},
    "mtt_motor_generator_united": {"electrical": 10, "rotational": 9},
    "rack_pinion_translational": {"electrical": 4, "rotational": 3, "translational": 3},
    "wheatstone_rc_united": {"electrical": 12},
}


def test_there_are_ten_or_more_united_examples():
    assert len(UNITED) >= 10 and sorted(UNITED_DOMAINS) == [p.stem for p in UNITED]


@pytest.mark.parametrize("path", UNITED, ids=[p.stem for p in UNITED])
def test_united_example_checks_clean_with_every_unit_determined(path: Path):
    report = infer_units(bgc.load(str(path)), strict=True)
    assert report.warnings == ()
    assert domains(report) == UNITED_DOMAINS[path.stem]


def test_energy_variables_of_the_united_motor():
    report = infer_units(bgc.load(str(ROOT / "tests/units/ctms_dc_motor_united.bg")))
    assert report.unit("inductance.p").text == "V*s" and report.unit("inertia.p").text == "N*m*s"
    bonds = {b.bond: (b.efforts[0].text, b.flows[0].text) for b in report.bonds}
    assert bonds["b1"] == ("V", "A") and bonds["b5"] == ("N*m", "rad/s")


def test_duffing_peer_is_rejected_as_written():
    """BondGraphTools' unit coefficients (e = q + q^3) disagree with its flow in m/s."""
    with pytest.raises(BgcError) as caught:
        infer_units(bgc.load("tests/peers/bgt_duffing.bg"))
    assert [d.message for d in caught.value.diagnostics] == [
        "unit mismatch in the relation of C element 'spring': expected N, got m"]


# ---- gradual inference ------------------------------------------------------------------------

_UNIT_FREE = """
model rc
  param R1 = 2
  param C1 = 1e-3
  Se source = 5
  0 node
  R r = R1
  C c = C1
  bond source -> node
  bond node -> r
  bond node -> c
end
"""


def test_a_unit_free_model_checks_silently_and_infers_nothing():
    report = check(_UNIT_FREE)
    assert report.quantities == {} and all(u is None for b in report.bonds for u in b.efforts + b.flows)


def test_strict_units_warns_about_every_open_quantity_and_bond():
    warnings = check(_UNIT_FREE, strict=True).warnings
    assert {w.severity for w in warnings} == {Severity.WARNING}
    assert [w.message for w in warnings] == [
        "the unit of parameter 'R1' is not determined: declare it with [unit]",
        "the unit of parameter 'C1' is not determined: declare it with [unit]",
        *(f"the units of bond 'b{k}' are not determined: effort, flow" for k in (1, 2, 3))]


@pytest.mark.parametrize("rate", ["1 - x", "exp(x)", "log(x)", "acos(1 + x) + 1", "pwm(T, 0.5) - x"])
def test_an_equation_model_without_units_is_not_checked_against_the_seconds_of_der(rate):
    """``der(x) = 1 - x`` differs by 1/s whatever x's unit, and ``der(x) = exp(x)`` makes x a number
    of seconds; with no unit declared, neither is an error (nor is x reported as seconds)."""
    report = check(f"model ode\n  param T = 1e-3\n  der(x) = {rate}\n  output y = x\nend\n")
    assert report.unit("x") is None and report.unit("y") is None


def test_strict_units_reports_the_undeclared_mismatch_as_a_warning():
    warnings = [w.message for w in check("model ode\n  der(x) = 1 - x\nend\n", strict=True).warnings]
    assert warnings == ["the unit of state 'x' is not determined: declare it with [unit]",
                        "unit mismatch in der(x), the rate of state 'x': its sides differ by a factor of 1/s, "
                        "whatever the unit of state 'x' (no unit of it is declared, so this is not an error)"]


def test_a_declared_unit_in_the_mismatch_makes_it_an_error_even_where_the_unknowns_cancel():
    with pytest.raises(BgcError, match=r"its sides differ by a factor of 1/\(m\*s\), whatever the unit of state 'x'"):
        check("model ode\n  param k = 2 [m]\n  der(x) = x * k\nend\n")


_RPM = """
model flywheel
  param J = 0.1 [kg*m^2]
  param L = 10 [mH]
  param duty = 50 [percent]
  param M0 = 2
  Se drive = M0 * duty / 100
  I rotor = J
  R friction = 0.01
  1 shaft
  bond drive -> shaft
  bond shaft -> rotor
  bond shaft -> friction
  output n = rotor.f * 60 / (2*pi) [rpm]
  param i0 = 2 [A]
  signal flux = L * i0
end
"""


def test_a_scale_that_came_through_a_number_is_not_claimed():
    """n = f * 60/(2 pi) [rpm] makes f's numbers rad/s, not rpm, and M0 * duty/100 with duty in
    percent leaves M0 in N*m: a number may convert a scale, so an inferred unit whose scale is not
    1 and came through one is left open (its dimension still checked); a product of declared
    units keeps its scale (the flux of 10 mH at 2 A is 20 mH*A)."""
    report = check(_RPM)
    assert {b.flows[0] for b in report.bonds} == {None} and report.unit("M0") is None
    assert report.unit("flux").text == "mH*A" and report.unit("rotor.p").text == "N*m*s"


def test_one_declared_voltage_determines_the_circuit():
    report = check(_UNIT_FREE.replace("Se source = 5", "param U = 5 [V]\n  Se source = U"))
    assert {(b.efforts[0].text, b.flows[0].text) for b in report.bonds} == {("V", "A")}
    assert report.unit("R1").text == "Ohm" and report.unit("C1").text == "F" and report.unit("c.q").text == "C"


def test_a_pseudo_effort_does_not_guess_its_flow():
    """A temperature's partner may be a heat flow (pseudo) or an entropy flow: left open."""
    report = check(_UNIT_FREE.replace("Se source = 5", "param T0 = 300 [K]\n  Se source = T0"))
    assert {b.efforts[0].text for b in report.bonds} == {"K"} and {b.flows[0] for b in report.bonds} == {None}


def test_numbers_take_the_unit_of_their_place():
    report = check("""
model signals
  param T0 = 20 [degC]
  param t1 = 2 [s]
  signal T = T0 + 5 * step(t - t1) [degC]
  signal ramp_up = T0 * (1 + 0.1 * sin(t)) [degC]
  signal late = step(t - 3) + piecewise(t > 5, 1, 0)
end
""")
    assert report.unit("T").text == "degC" and report.unit("late") is None


def test_a_difference_of_logarithms_of_one_unit_is_dimensionless():
    report = check("""
model lmtd
  param a = 30 [K]
  param b = 10 [K]
  signal dT = (a - b) / (log(a) - log(b))
end
""")
    assert report.unit("dT").text == "K"


def test_a_sine_source_takes_the_unit_of_its_bond():
    report = check("""
model shaker
  param f0 = 2 [Hz]
  param m = 1 [kg]
  Se force: e = sin(2 * pi * f0 * t)
  I mass = m
  bond force -> mass
  output v = mass.f [m/s]
end
""")
    assert (report.bonds[0].efforts[0].text, report.bonds[0].flows[0].text) == ("N", "m/s")


# ---- units handed on ----------------------------------------------------------------------------


def test_compiled_states_and_outputs_carry_their_units():
    system = bgc.compile_model("models/shunt_motor.bg")
    assert {s.name: s.unit for s in system.states} == {"armature_L.p": "V*s", "flywheel.p": "N*m*s"}
    assert {o.target.name: o.unit for o in system.outputs}["omega"] == "rad/s"
    assert {p.name: p.unit for p in system.parameters}["R_f"] == "Ohm"


@pytest.mark.parametrize("backend", ["python", "c"])
def test_the_compiled_model_gives_the_units_of_its_derivatives(backend, tmp_path):
    """rhs() returns d(p)/dt of the armature's flux linkage (V*s) and the flywheel's momentum (N*m*s):
    a voltage and a torque."""
    from bgc.build import load_backend

    model = load_backend(bgc.compile_model("models/shunt_motor.bg"), backend, cache_dir=tmp_path)
    assert model.STATE_UNITS == ("V*s", "N*m*s") and model.DERIVATIVE_UNITS == ("V", "N*m")


def test_compiling_without_the_unit_check():
    system = bgc.compile_model("tests/peers/bgt_duffing.bg", check_units=False)
    assert [s.unit for s in system.states] == [None, None]


# ---- the command line ---------------------------------------------------------------------------


def _bgc(*args: str, seed: str = "0") -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONHASHSEED=seed, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "bgc", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=120, env=env)


def test_check_units_lists_every_bond():
    result = _bgc("check", "--units", "models/shunt_motor.bg")
    assert result.returncode == 0, result.stderr
    table = result.stdout.split("  units of bonds:\n")[1].splitlines()
    assert table[0].split() == ["bond", "effort", "flow", "domain"]
    rows = [line.split() for line in table[1:11]]
    assert rows[0] == ["b1", "V", "A", "electrical"] and rows[9] == ["b10", "N*m", "rad/s", "rotational"]
    assert "    flywheel.p    N*m*s" in result.stdout.splitlines()
    assert result.stdout.endswith(format_units(infer_units(bgc.load("models/shunt_motor.bg"))) + "\n")


def test_check_units_is_the_same_whatever_the_hash_seed():
    runs = {_bgc("check", "--units", "models/heat_exchanger.bg", seed=seed).stdout for seed in ("1", "2")}
    assert len(runs) == 1


def test_strict_units_prints_warnings_and_succeeds(tmp_path: Path):
    path = tmp_path / "rc.bg"
    path.write_text(_UNIT_FREE, encoding="utf-8")
    result = _bgc("check", "--strict-units", str(path))
    assert result.returncode == 0
    lines = result.stderr.splitlines()
    assert lines[0] == f"{path}:3:9: warning: the unit of parameter 'R1' is not determined: declare it with [unit]"
    assert lines[-1] == "5 warnings generated."


def test_plot_axes_carry_the_units(tmp_path: Path, monkeypatch, capsys):
    """``bgc simulate --plot``: each panel's axis says its variable's unit (a state's, an output's)."""
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    from bgc import cli

    labels: list[list[str]] = []
    save = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", lambda figure, *a, **k: (
        labels.append([axis.get_ylabel() for axis in figure.axes] + [figure.axes[-1].get_xlabel()]),
        save(figure, *a, **k))[1])
    code = cli.main(["simulate", str(ROOT / "models" / "shunt_motor.bg"), "--t-end", "0.1",
                     "--vars", "omega", "armature_L.p", "--plot", str(tmp_path / "run.png")])
    assert code == 0, capsys.readouterr().err
    assert labels == [["omega [rad/s]", "armature_L.p [V*s]", "t [s]"]]
