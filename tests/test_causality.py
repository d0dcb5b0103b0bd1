"""SCAP: strokes, storage causality, conflicts that name elements, zero-order causal paths."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import bgc
from bgc import ode
from bgc.causality import Causality, assign_causality
from bgc.diagnostics import BgcError, render_all
from bgc.ir import Stroke
from bgc.pipeline import compile_file

ROOT = Path(__file__).resolve().parents[1]


def causal(text: str, tmp_path: Path, name: str = "m.bg"):
    path = tmp_path / name
    path.write_text(text)
    return assign_causality(bgc.load(str(path)))


def conflict(text: str, tmp_path: Path) -> str:
    path = tmp_path / "m.bg"
    path.write_text(text)
    with pytest.raises(BgcError) as info:
        assign_causality(bgc.load(str(path)))
    return render_all(info.value, {str(path): text})


def test_shunt_motor_strokes_follow_the_junction_rules():
    c = assign_causality(bgc.load(str(ROOT / "models" / "shunt_motor.bg")))
    assert dict(c.storage) == {"armature_L": Causality.INTEGRAL, "flywheel": Causality.INTEGRAL}
    m = c.model
    # the supply imposes effort on the 0-junction; an I in integral causality receives effort
    assert c.receives_effort(next(b for b in m.bonds if b.tail == "supply"), "j_supply")
    assert c.receives_effort(next(b for b in m.bonds if b.head == "armature_L"), "armature_L")
    # a gyrator receives the same kind of variable at both ports
    gy = [b for b in m.bonds if "motor" in (b.head, b.tail)]
    assert {c.receives_effort(b, "motor") for b in gy} == {False}
    for junction, strong_gets_effort in (("j_supply", True), ("j_armature", False), ("j_shaft", False)):
        bonds = [b for b in m.bonds if junction in (b.head, b.tail)]
        strong = [b for b in bonds if c.receives_effort(b, junction) is strong_gets_effort]
        assert len(strong) == 1, junction


def test_two_capacitors_on_one_zero_junction_give_one_derivative_causality(tmp_path):
    c = causal("""model m
  Sf pump = 1
  0 j
  C c1 = 1
  C c2 = 2
  bond pump -> j
  bond j -> c1
  bond j -> c2
end""", tmp_path)
    assert dict(c.storage) == {"c1": Causality.INTEGRAL, "c2": Causality.DERIVATIVE}
    assert c.decisions == (
        "C element 'c2' has derivative causality: the causality of C element 'c1' determines its effort",)


def test_user_fixed_stroke_asks_for_derivative_causality(tmp_path):
    c = causal("""model m
  Se push = 1
  1 j
  I mass = 2
  R damper = 3
  bond push -> j
  bond j |-> mass
  bond j -> damper
end""", tmp_path)
    assert c.storage["mass"] is Causality.DERIVATIVE
    assert c.strokes["b2"] is Stroke.TAIL
    assert "the causal stroke fixed on bond 'b2'" in c.decisions[0]


def test_two_flow_sources_on_a_one_junction_is_a_conflict_naming_both(tmp_path):
    text = """model m
  Sf a = 1
  Sf b = 2
  1 j
  R r = 1
  bond a -> j
  bond b -> j
  bond j -> r
end
"""
    message = conflict(text, tmp_path)
    first = message.splitlines()[0]
    assert first.endswith(
        "error: causal conflict at 1-junction 'j': flow source 'a' and flow source 'b' both impose flow")
    assert first.startswith(f"{tmp_path / 'm.bg'}:3:3:")
    assert "note: flow source 'a' is declared here" in message


def test_two_effort_sources_on_a_zero_junction_is_a_conflict(tmp_path):
    message = conflict("""model m
  Se a = 1
  Se b = 2
  0 j
  R r = 1
  bond a -> j
  bond b -> j
  bond j -> r
end
""", tmp_path)
    assert "causal conflict at 0-junction 'j': effort source 'a' and effort source 'b' both impose effort" in message
    assert "note: they meet on bond 'b2'" in message


def test_buck_converter_with_both_switches_on_is_a_conflict(tmp_path):
    """Fig. 12.46: with both switches closed the source is short-circuited by the diode."""
    message = conflict("""model buck_both_on
  param E = 100
  Se source = E
  Se diode_closed = 0     # an ideal closed switch imposes zero voltage
  0 node
  I coil = 0.05
  1 branch
  bond source -> node
  bond diode_closed -> node
  bond node -> branch
  bond branch -> coil
end
""", tmp_path)
    assert "causal conflict at 0-junction 'node'" in message
    assert "'diode_closed'" in message and "'source'" in message


def test_algebraic_loop_between_resistors_is_reported_and_solved(tmp_path):
    path = tmp_path / "loop.bg"
    path.write_text("""model loop
  Se u = 10
  1 j1; 0 j2; 1 j3
  R r1 = 1
  R r2 = 2
  R r3 = 3
  C c = 1
  bond u -> j1
  bond j1 -> r1
  bond j1 -> j2
  bond j2 -> r2
  bond j2 -> j3
  bond j3 -> r3
  bond j3 -> c
end
""")
    system = compile_file(str(path))
    decisions = "\n".join(system.decisions)
    assert "zero-order causal path" in decisions
    assert "algebraic loop 1 through" in decisions and "r1" in decisions and "r2" in decisions
    assert "solved symbolically" in decisions
    # check against the hand solution: u_c = q; current through r1: i = (10 - v)/1, v node voltage
    from bgc.reference import evaluate
    derivatives, _ = evaluate(system, 0.0, [1.5])
    # node j2 voltage v: (10 - v)/1 = v/2 + (v - 1.5)/3  ->  v = (10 + 0.5) / (1 + 1/2 + 1/3)
    v = (10 + 1.5 / 3) / (1 + 0.5 + 1 / 3)
    assert derivatives[0] == pytest.approx((v - 1.5) / 3, rel=1e-12)


def test_nonlinear_algebraic_loop_becomes_a_newton_block(tmp_path):
    path = tmp_path / "nl.bg"
    path.write_text("""model nl
  Se u = 10
  1 j1; 0 j2; 1 j3
  R r1 = 1
  R r2: f = e^3
  R r3 = 3
  C c = 1
  bond u -> j1
  bond j1 -> r1
  bond j1 -> j2
  bond j2 -> r2
  bond j2 -> j3
  bond j3 -> r3
  bond j3 -> c
end
""")
    system = compile_file(str(path))
    blocks = [s for s in system.steps if isinstance(s, ode.NewtonBlock)]
    assert len(blocks) == 1
    assert system.jacobian is not None  # analytic: the implicit function theorem through the Newton block
    from bgc.reference import evaluate
    derivatives, _ = evaluate(system, 0.0, [1.5])
    # v solves (10 - v) = v^3 + (v - 1.5)/3; check the residual of the reported current
    import scipy.optimize
    v = scipy.optimize.brentq(lambda v: (10 - v) - v**3 - (v - 1.5) / 3, 0, 10)
    assert derivatives[0] == pytest.approx((v - 1.5) / 3, rel=1e-9)


def test_bgc_causality_prints_every_bond_and_storage_element():
    result = subprocess.run([sys.executable, "-m", "bgc", "causality", "models/shunt_motor.bg"],
                            cwd=ROOT, capture_output=True, text=True, check=True)
    lines = result.stdout.splitlines()
    assert lines[0] == "causality of model shunt_motor"
    assert "  b5   j_armature ->| armature_L    effort into armature_L" in lines
    assert "  I flywheel: integral causality" in lines
    assert sum(1 for line in lines if line.startswith("  b")) == 10


def test_conflict_from_the_command_line_exits_2_without_traceback(tmp_path):
    path = tmp_path / "c.bg"
    path.write_text("model c\n  Sf a = 1\n  Sf b = 1\n  1 j\n  bond a -> j\n  bond b -> j\nend\n")
    result = subprocess.run([sys.executable, "-m", "bgc", "causality", str(path)], capture_output=True, text=True)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert ": error: causal conflict at 1-junction 'j'" in result.stderr


def test_a_free_choice_that_leads_to_a_conflict_later_is_taken_back(tmp_path):
    """Sf into a 0-junction, a gyrator and a resistor closing a loop of junctions: the first free
    choice (the R receives flow) only meets a conflict two choices later, at j4; the search goes
    back and lets the R receive effort, the one consistent causality."""
    result = causal("""
model loop
  R r2 = 1
  GY gy1 = 1
  Sf sf1 = 1
  0 j1
  0 j2
  1 j3
  1 j4
  bond j3 -> j2
  bond j3 -> j1
  bond j4 -> r2
  bond j4 -> j1
  bond j2 -> gy1.1
  bond gy1.2 -> j4
  bond sf1 -> j2
end
""", tmp_path)
    strokes = result.strokes
    assert strokes["b3"] is Stroke.HEAD  # r2 receives effort: f = e / R
    assert strokes["b5"] is Stroke.TAIL and strokes["b6"] is Stroke.HEAD  # the gyrator receives flow at both ports
    assert any("'r2' chosen to receive effort" in d for d in result.decisions)


# ---- bgc check assigns causality ------------------------------------------------------------


def test_check_assigns_causality_and_says_so(capsys, monkeypatch):
    from bgc import cli

    monkeypatch.chdir(ROOT)
    assert cli.main(["check", "models/unbalanced_rotor.bg"]) == 0
    last = capsys.readouterr().out.splitlines()[-1]
    assert last == ("  causality:  assigned (no conflict): 4 storage elements in integral causality, "
                    "2 in derivative causality (m2_x, m2_y)")
    with pytest.raises(SystemExit):
        cli.main(["check", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "assign causality (SCAP, so that a causal conflict is an error here)" in text
    assert "algebraic loops and singular constraints are found by 'bgc equations' and 'bgc compile'" in text


def test_check_reports_a_causal_conflict_with_its_place(capsys, monkeypatch):
    from bgc import cli

    monkeypatch.chdir(ROOT)
    assert cli.main(["check", "tests/errors/causal_conflict.bg"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tests/errors/causal_conflict.bg:4:3: error: causal conflict at 0-junction 'rail'")
