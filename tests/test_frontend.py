"""The front end: text -> parse tree -> IR (bgc.dsl), then the flat model (bgc.elaborate).

Each test builds a small model and checks the IR record by record: kinds, relations as sympy
expressions, bonds with their ports and strokes, parameters and their values, events, units,
descriptions, spans.  The error messages themselves are tested as text in test_errors.py.
"""

from __future__ import annotations

import ast
import re
import textwrap
from pathlib import Path

import pytest
import sympy

import bgc
from bgc import dsl, ir
from bgc.diagnostics import BgcError, Diagnostic, Note, Span, render, render_all
from bgc.expr import pulse, pwm, ramp, step
from bgc.expr import symbol as S
from bgc.ir import ElementKind as K
from bgc.ir import Stroke, Trigger

ROOT = Path(__file__).resolve().parent.parent

TANK_LIBRARY = """\
# a library of submodels
model tank "a tank with an outlet valve"
  param A = 1 [m^2] "area"
  param rho = 1000 [kg/m^3]
  input u = 0 "valve opening"
  C store = A / (rho * 9.81)
  R valve: f = u * sqrt(abs(e))
  0 j0
  bond j0 -> store
  bond j0 -> valve
  port inlet = j0
  output level = store.q / A [m]
end
"""

EVERY_CONSTRUCT = """\
import "lib/tank.bg"

# every construct of the README, once
model all "every construct"
  param k = 2 [N/m] "stiffness"
  param m = 0.5 [kg]; param b = k / 4 [N*s/m]
  param n = 3
  input u_in = 1 [V] "drive"
  Se src = 10
  Sf fsrc = 0.1
  MSe drive: e = u_in * step(t - 1)
  MSf msf: f = ramp(t) + pulse(1, 2) + pwm(0.1, 0.5)
  C spring = 1/k
  I mass = m
  R damper = b
  R valve: f = 2*sign(e)*sqrt(2/1000*abs(e))
  I cart: f = p/(m + m*step(t-0.2))
  TF gear = n
  GY gyr = 0.5
  MTF mtf: m = 1 + mass.f
  MGY mgy: r = k * spring.q
  C(2) crystal: e1 = q1/1 - q2/2, e2 = -q1/2 + q2/3
  MTF[2] rot: m = [[cos(th), -sin(th)], [sin(th), cos(th)]]
  0 j0; 1 j1
  0[2] ra; 1[2] rb
  De det
  SS r1: e = mass.p
  I[2] body: I = diag(1, 2)
  TF axis = [[0], [1]]
  SS stick: f = 0
  C heat: e = q / (2 * spring.q)
  tank T1: A = 2, u = 0.5
  signal err = 1 - spring.e [N] "error"
  der(th) = mass.f
  init th = pi/2
  init mass.p = m * 2
  mode sw = 0 "switch"
  when rising(mass.f - 1) if sw == 0: sw = 1, reinit mass.p = 0
  when at(2.5): sw = 0
  when falling(mass.f + 1): sw = 0
  when crossing(spring.e): sw = 1
  bond src -> j1
  bond j1 ->| mass
  bond j1 |-> spring
  bond named: j1 -> damper
  bond j1 -> gear
  bond gear -> j0
  bond j0 -> T1.inlet
  bond fsrc -> j0
  bond drive -> j1
  bond msf -> j0
  bond j0 -> valve
  bond j1 -> cart
  bond j1 -> gyr
  bond gyr -> mtf
  bond mtf -> mgy
  bond mgy -> j0
  bond j0 -> crystal.1
  bond j1 -> crystal.2
  bond[2] ra -> rot
  bond[2] rot -> rb
  bond j0 -> det
  bond r1 -> j1
  bond[2] rb -> body
  bond j1 -> axis
  bond[2] axis -> rb
  bond stick -> j0
  bond j0 -> heat
  output x = spring.q [m] "position", v = mass.f
  output w2 = body.f_2 "second component of a multibond flow"
end
"""


def write(directory: Path, name: str, text: str) -> Path:
    path = directory / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def load(text: str, **kwargs) -> ir.Model:
    return bgc.load_text(textwrap.dedent(text), "test.bg", **kwargs)


def errors(text: str) -> list[str]:
    with pytest.raises(BgcError) as caught:
        load(text)
    return [d.message for d in caught.value.diagnostics]


def same(a, b) -> bool:
    """Two sympy expressions (or matrices) are mathematically equal."""
    difference = sympy.simplify(sympy.Matrix(a) - sympy.Matrix(b)) if isinstance(a, sympy.MatrixBase) else \
        sympy.simplify(a - b)
    return difference == 0 or (isinstance(difference, sympy.MatrixBase) and difference.is_zero_matrix)


@pytest.fixture(scope="module")
def every(tmp_path_factory) -> ir.Model:
    directory = tmp_path_factory.mktemp("every")
    write(directory, "lib/tank.bg", TANK_LIBRARY)
    return bgc.load(str(write(directory, "all.bg", EVERY_CONSTRUCT)))


def relation(model: ir.Model, element: str, variable: str) -> sympy.Basic:
    found = model.element(element).relation(variable)
    assert found is not None, f"{element} has no relation for {variable}"
    return found.expr.value


def bond(model: ir.Model, name: str) -> ir.Bond:
    return next(b for b in model.bonds if b.name == name)


# ---- every construct ------------------------------------------------------------------------


def test_model_name_description_and_path(every):
    assert every.name == "all"
    assert every.description == "every construct"
    assert every.path.endswith("all.bg")
    assert [p for p, _ in every.sources][-1].endswith("tank.bg")


def test_element_kinds(every):
    kinds = {e.name: e.kind for e in every.elements}
    assert kinds == {
        "src": K.SE, "fsrc": K.SF, "drive": K.MSE, "msf": K.MSF, "spring": K.C, "mass": K.I,
        "damper": K.R, "valve": K.R, "cart": K.I, "gear": K.TF, "gyr": K.GY, "mtf": K.MTF, "mgy": K.MGY,
        "crystal": K.C, "rot": K.MTF, "j0": K.ZERO, "j1": K.ONE, "ra": K.ZERO, "rb": K.ONE, "det": K.DE,
        "r1": K.SS, "body": K.I, "axis": K.TF, "stick": K.SS, "heat": K.C,
        "T1.store": K.C, "T1.valve": K.R, "T1.j0": K.ZERO,
    }
    assert [e.name for e in every.elements][:3] == ["src", "fsrc", "drive"]  # in declaration order


def test_principal_values_become_the_first_relation(every):
    assert [(r.variable, r.expr.value) for r in every.element("src").relations] == [("e", 10)]
    assert relation(every, "fsrc", "f") == sympy.Rational(1, 10)
    assert relation(every, "spring", "C") == 1 / S("k")
    assert relation(every, "mass", "I") == S("m")
    assert relation(every, "damper", "R") == S("b")
    assert relation(every, "gear", "m") == S("n")
    assert relation(every, "gyr", "r") == sympy.Rational(1, 2)


def test_relations_use_the_elements_own_port_variables(every):
    e = S("valve.e")
    assert same(relation(every, "valve", "f"), 2 * sympy.sign(e) * sympy.sqrt(sympy.Rational(2, 1000) * abs(e)))
    m, t = S("m"), S("t")
    assert same(relation(every, "cart", "f"), S("cart.p") / (m + m * step(t - sympy.Rational(1, 5))))
    assert relation(every, "drive", "e") == S("u_in") * step(t - 1)
    assert relation(every, "msf", "f") == ramp(t) + pulse(t, 1, 2) + pwm(t, sympy.Rational(1, 10),
                                                                        sympy.Rational(1, 2))
    assert relation(every, "mtf", "m") == 1 + S("mass.f")  # another element's port variable
    assert relation(every, "mgy", "r") == S("k") * S("spring.q")
    assert relation(every, "r1", "e") == S("mass.p")
    assert relation(every, "stick", "f") == 0
    assert relation(every, "heat", "e") == S("heat.q") / (2 * S("spring.q"))  # a modulated C
    assert every.element("det").relations == ()
    assert every.element("j0").relations == ()


def test_multiport_field(every):
    crystal = every.element("crystal")
    assert (crystal.ports, crystal.dimension) == (2, 1)
    q1, q2 = S("crystal.q1"), S("crystal.q2")
    assert [r.variable for r in crystal.relations] == ["e1", "e2"]
    assert same(relation(every, "crystal", "e1"), q1 - q2 / 2)
    assert same(relation(every, "crystal", "e2"), -q1 / 2 + q2 / 3)
    assert (bond(every, "b17").head, bond(every, "b17").head_port) == ("crystal", "1")
    assert (bond(every, "b18").head, bond(every, "b18").head_port) == ("crystal", "2")


def test_multibond_elements_and_bonds(every):
    rot = every.element("rot")
    assert (rot.dimension, rot.ports) == (2, 1)
    th = S("th")
    assert relation(every, "rot", "m") == sympy.ImmutableMatrix([[sympy.cos(th), -sympy.sin(th)],
                                                                 [sympy.sin(th), sympy.cos(th)]])
    assert every.element("ra").dimension == 2 and every.element("rb").dimension == 2
    assert relation(every, "body", "I") == sympy.ImmutableMatrix([[1, 0], [0, 2]])
    assert every.element("body").dimension == 2
    assert [(b.tail, b.head, b.dimension) for b in every.bonds if b.dimension > 1] == [
        ("ra", "rot", 2), ("rot", "rb", 2), ("rb", "body", 2), ("axis", "rb", 2)]
    assert every.outputs[-1].expr.value == S("body.f_2")  # a component of a multibond flow


def test_embedding_transformer_joins_a_scalar_port_to_a_multibond(every):
    assert relation(every, "axis", "m") == sympy.ImmutableMatrix([[0], [1]])
    port1 = bond(every, "b24")
    port2 = bond(every, "b25")
    assert (port1.head, port1.head_port, port1.dimension) == ("axis", "1", 1)
    assert (port2.tail, port2.tail_port, port2.dimension) == ("axis", "2", 2)


def test_bonds_tail_head_and_strokes(every):
    assert (bond(every, "b1").tail, bond(every, "b1").head, bond(every, "b1").fixed_stroke) == ("src", "j1", None)
    assert bond(every, "b2").fixed_stroke is Stroke.HEAD  # bond j1 ->| mass
    assert bond(every, "b3").fixed_stroke is Stroke.TAIL  # bond j1 |-> spring
    named = bond(every, "named")
    assert (named.tail, named.head, named.tail_port, named.head_port) == ("j1", "damper", "", "")
    assert len(every.bonds) == 29
    assert len({b.name for b in every.bonds}) == 29


def test_two_port_ports_follow_power_direction(every):
    assert (bond(every, "b5").head, bond(every, "b5").head_port) == ("gear", "1")  # power flows in
    assert (bond(every, "b6").tail, bond(every, "b6").tail_port) == ("gear", "2")  # and out
    assert (bond(every, "b14").tail_port, bond(every, "b14").head_port) == ("2", "1")  # gyr -> mtf


def test_parameters_units_descriptions_values(every):
    table = {p.name: (p.unit, p.description, p.value) for p in every.parameters}
    assert table == {
        "k": ("N/m", "stiffness", 2.0), "m": ("kg", "", 0.5), "b": ("N*s/m", "", 0.5), "n": (None, "", 3.0),
        "T1.A": ("m^2", "area", 2.0), "T1.rho": ("kg/m^3", "", 1000.0),
    }
    assert every.parameters[2].expr.value == S("k") / 4


def test_inputs_signals_states_inits(every):
    (u_in,) = every.inputs
    assert (u_in.name, u_in.default.value, u_in.unit, u_in.description) == ("u_in", 1, "V", "drive")
    signals = {s.name: s for s in every.signals}
    assert signals["err"].expr.value == 1 - S("spring.e")
    assert (signals["err"].unit, signals["err"].description) == ("N", "error")
    assert signals["T1.u"].expr.value == sympy.Rational(1, 2)  # a submodel input set by its instance
    (th,) = every.states
    assert (th.name, th.derivative.value) == ("th", S("mass.f"))
    assert [(i.target.name, i.expr.value) for i in every.inits] == [("th", sympy.pi / 2), ("mass.p", 2 * S("m"))]


def test_modes_and_events(every):
    (sw,) = every.modes
    assert (sw.name, sw.initial.value, sw.description) == ("sw", 0, "switch")
    rising, at, falling, crossing = every.events
    assert (falling.trigger, falling.expr.value) == (Trigger.FALLING, S("mass.f") + 1)
    assert (crossing.trigger, crossing.expr.value) == (Trigger.CROSSING, S("spring.e"))
    assert rising.trigger is Trigger.RISING
    assert rising.expr.value == S("mass.f") - 1
    assert rising.guard.value == sympy.Eq(S("sw"), 0)
    assert [(a.target.name, a.expr.value, a.reinit) for a in rising.actions] == [("sw", 1, False),
                                                                                 ("mass.p", 0, True)]
    assert at.trigger is Trigger.AT and at.expr.value == sympy.Rational(5, 2) and at.guard is None
    assert [(a.target.name, a.expr.value) for a in at.actions] == [("sw", 0)]


def test_outputs(every):
    outputs = {o.name: (o.expr.value, o.unit, o.description) for o in every.outputs}
    assert outputs == {
        "T1.level": (S("T1.store.q") / S("T1.A"), "m", ""),
        "x": (S("spring.q"), "m", "position"),
        "v": (S("mass.f"), None, ""),
        "w2": (S("body.f_2"), None, "second component of a multibond flow"),
    }


def line_of(text: str, statement: str) -> int:
    return text.splitlines().index(statement) + 1


def test_spans_point_at_the_source(every):
    spring = every.element("spring")
    assert (spring.span.line, spring.span.column, spring.span.end_column) == (
        line_of(EVERY_CONSTRUCT, "  C spring = 1/k"), 3, 17)
    k = every.parameters[0]
    k_line = line_of(EVERY_CONSTRUCT, '  param k = 2 [N/m] "stiffness"')
    assert (k.span.line, k.span.column, k.span.end_column) == (k_line, 9, 10)
    store = every.element("T1.store")
    assert store.span.path.endswith("tank.bg")
    assert store.span.line == line_of(TANK_LIBRARY, "  C store = A / (rho * 9.81)")
    assert bond(every, "b1").span.line == line_of(EVERY_CONSTRUCT, "  bond src -> j1")


# ---- the parsed layer -----------------------------------------------------------------------


def test_parse_keeps_kinds_as_written_and_separates_principal_from_relations():
    source = dsl.parse(textwrap.dedent("""\
        model a
          C c1 = 1
          R r: f = e
          tank T
        end
        model b
        end
    """), "x.bg")
    assert [m.name for m in source.models] == ["a", "b"]
    c1, r, tank = source.models[0].elements
    assert (c1.kind, c1.principal.value, c1.relations) == ("C", 1, ())
    assert (r.kind, r.principal, [x.variable for x in r.relations]) == ("R", None, ["f"])
    assert (tank.kind, tank.name) == ("tank", "T")  # a submodel instance, resolved later
    assert c1.kind_span == Span("x.bg", 2, 3, 2, 4)


def test_the_last_model_of_a_file_is_the_default():
    text = """\
        model first
          Se s = 1
          R r = 1
          bond s -> r
        end
        model second
          Sf s = 1
          C c = 1
          bond s -> c
        end
    """
    assert load(text).name == "second"
    assert load(text, model="first").name == "first"
    with pytest.raises(BgcError) as caught:
        load(text, model="third")
    assert caught.value.diagnostics[0].message == "no model named 'third'"


def test_numbers_are_exact_rationals():
    model = load("""\
        model m
          param a = 2.5e3
          param b = .5
          param c = 1.
          param d = 1e-3
          param e0 = 0.1 + 0.2
        end
    """)
    values = [p.expr.value for p in model.parameters]
    assert values == [2500, sympy.Rational(1, 2), 1, sympy.Rational(1, 1000), sympy.Rational(3, 10)]
    assert all(isinstance(v, sympy.Rational) for v in values)


def test_operator_precedence_and_associativity():
    model = load("""\
        model m
          param a = -2^2
          param b = 2^3^2
          param c = 2**3
          param d = 1 - 2 - 3
          param e0 = 8 / 2 / 2
          param f0 = 1 + 2 * 3
        end
    """)
    assert [p.value for p in model.parameters] == [-4.0, 512.0, 8.0, -4.0, 2.0, 7.0]


def test_functions_and_conditions():
    model = load("""\
        model m
          param lo = 0
          input x
          signal a = limit(x, lo, 1) + min(x, 1, 2) + max(x, 0) + atan2(x, 1)
          signal b = piecewise(x < 0, -1, x > 1 and not x > 2, 1, 0)
          signal c = pulse(t, 1, 2) + exp(log(x))
        end
    """)
    x, t = S("x"), S("t")
    a, b, c = (s.expr.value for s in model.signals)
    assert a == bgc.expr.limit(x, S("lo"), 1) + sympy.Min(x, 1) + sympy.Max(x, 0) + sympy.atan(x)
    assert b == sympy.Piecewise((-1, x < 0), (1, sympy.And(x > 1, sympy.Not(x > 2))), (0, True))
    assert c == pulse(t, 1, 2) + x
    assert model.inputs[0].default is None


def test_diag_builds_a_matrix():
    model = load("""\
        model m
          Se s = 1
          C(2) field: C = diag(1, 2)
          0 j
          bond s -> j
          bond j -> field.1
          bond j -> field.2
        end
    """)
    assert relation(model, "field", "C") == sympy.ImmutableMatrix([[1, 0], [0, 2]])


# ---- submodels ------------------------------------------------------------------------------


SUBMODELS = """\
    model valve
      param k = 1
      R orifice: f = k * e
      0 j
      bond j -> orifice
      port p = j
    end

    model tank
      param A = 1 [m^2]
      param depth = 2 * A
      C store = A
      valve V: k = A / 2
      0 level
      bond level -> store
      bond level -> V.p
      port inlet = level
    end

    model plant
      param big = 5
      Sf pump = 0.1
      0 j
      tank T1: A = big
      tank T2
      bond pump -> j
      bond j -> T1.inlet
      bond j -> T2.inlet
    end
"""


def test_submodels_flatten_to_hierarchical_names():
    model = load(SUBMODELS)
    assert [e.name for e in model.elements] == [
        "pump", "j", "T1.store", "T1.V.orifice", "T1.V.j", "T1.level",
        "T2.store", "T2.V.orifice", "T2.V.j", "T2.level"]
    assert relation(model, "T1.V.orifice", "f") == S("T1.V.k") * S("T1.V.orifice.e")
    assert relation(model, "T2.store", "C") == S("T2.A")


def test_ports_bind_bonds_to_the_internal_node():
    model = load(SUBMODELS)
    ends = {b.name: (b.tail, b.head) for b in model.bonds}
    assert ends["b2"] == ("j", "T1.level")  # bond j -> T1.inlet, and port inlet = level
    assert ends["b3"] == ("j", "T2.level")
    assert ends["T1.b2"] == ("T1.level", "T1.V.j")  # a port of a nested instance
    assert ends["T1.V.b1"] == ("T1.V.j", "T1.V.orifice")


def test_instance_parameters_override_defaults_in_dependency_order():
    model = load(SUBMODELS)
    values = {p.name: p.value for p in model.parameters}
    assert values["T1.A"] == 5.0  # A = big
    assert values["T1.depth"] == 10.0  # 2 * A, with the overridden A
    assert values["T1.V.k"] == 2.5  # k = A / 2 in tank, A = big in plant
    assert values["T2.A"] == 1.0 and values["T2.depth"] == 2.0 and values["T2.V.k"] == 0.5
    overridden = next(p for p in model.parameters if p.name == "T1.A")
    assert overridden.expr.value == S("big") and overridden.unit == "m^2"


def test_parameters_are_evaluated_in_dependency_order():
    model = load("""\
        model m
          param a = b * 2
          param b = c + 1
          param c = sqrt(d)
          param d = 9
          param e0 = pi * d
        end
    """)
    values = {p.name: p.value for p in model.parameters}
    assert values == {"a": 8.0, "b": 4.0, "c": 3.0, "d": 9.0, "e0": pytest.approx(9 * 3.141592653589793)}
    assert [p.name for p in model.parameters] == ["a", "b", "c", "d", "e0"]  # order as declared


def test_submodel_inputs_become_signals():
    model = load("""\
        model lag
          param tau = 1
          input u = 0
          der(y) = (u - y) / tau
        end
        model top
          input drive = 1
          lag L: u = drive * 2
        end
    """)
    assert [i.name for i in model.inputs] == ["drive"]
    signals = {s.name: s.expr.value for s in model.signals}
    assert signals == {"L.u": 2 * S("drive")}
    assert model.states[0].name == "L.y"
    assert model.states[0].derivative.value == (S("L.u") - S("L.y")) / S("L.tau")


# ---- two-port ports -------------------------------------------------------------------------


def test_two_port_port_numbers_by_power_direction_and_by_name():
    model = load("""\
        model m
          Se s = 1
          TF a = 2
          GY g = 3
          I load = 1
          1 j1; 1 j2; 1 j3
          bond s -> j1
          bond j1 -> a
          bond a -> j2
          bond j3 -> g.2
          bond g -> j2
          bond j3 -> load
          bond j2 -> j3
        end
    """)
    ports = {b.name: (b.tail, b.tail_port, b.head, b.head_port) for b in model.bonds}
    assert ports["b2"] == ("j1", "", "a", "1")
    assert ports["b3"] == ("a", "2", "j2", "")
    assert ports["b4"] == ("j3", "", "g", "2")  # named
    assert ports["b5"] == ("g", "1", "j2", "")  # the other one is port 1, whatever the direction


# ---- imports --------------------------------------------------------------------------------


def test_import_is_relative_to_the_importing_file(tmp_path, monkeypatch):
    write(tmp_path, "project/lib/parts.bg", """\
        import "more/basic.bg"
        model tank
          C store = 1
          port inlet = store
        end
    """)
    write(tmp_path, "project/lib/more/basic.bg", """\
        model source
          Sf pump = 0.1
          port out = pump
        end
    """)
    main = write(tmp_path, "project/main.bg", """\
        import "lib/parts.bg"
        import "./lib/parts.bg"
        model plant
          source S
          tank T
          bond S.out -> T.inlet
        end
    """)
    monkeypatch.chdir(tmp_path)
    model = bgc.load("project/main.bg")
    assert [e.name for e in model.elements] == ["S.pump", "T.store"]
    assert [(b.tail, b.head) for b in model.bonds] == [("S.pump", "T.store")]
    assert sorted(p for p, _ in model.sources) == ["project/lib/more/basic.bg", "project/lib/parts.bg",
                                                     "project/main.bg"]
    assert bgc.load(str(main)).name == "plant"  # the same from an absolute path


def test_a_missing_import_names_the_path_it_looked_for(tmp_path):
    main = write(tmp_path, "m.bg", 'import "lib/x.bg"\nmodel m\nend\n')
    with pytest.raises(BgcError) as caught:
        bgc.load(str(main))
    (diagnostic,) = caught.value.diagnostics
    assert diagnostic.message == f"cannot find file '{tmp_path / 'lib' / 'x.bg'}'"
    assert (diagnostic.span.line, diagnostic.span.column) == (1, 8)


# ---- layout: continuation, comments, separators ---------------------------------------------


def test_line_continuation_inside_brackets_and_after_operators_and_commas():
    model = load("""\
        model m
          param a = (1 +
                     2)
          param b = 3 *
                    4
          signal s = max(a,
                         b)
          output x = a, y = b,
                 z = a + \\
                     b
        end
    """)
    assert [p.value for p in model.parameters] == [3.0, 12.0]
    assert model.signals[0].expr.value == sympy.Max(S("a"), S("b"))
    assert [o.name for o in model.outputs] == ["x", "y", "z"]
    assert model.outputs[2].expr.value == S("a") + S("b")


def test_a_matrix_may_span_lines():
    model = load("""\
        model m
          Se s = 1
          C(2) field: C = [[1, 0],
                           [0, 2]]
          0 j
          bond s -> j
          bond j -> field.1
          bond j -> field.2
        end
    """)
    assert relation(model, "field", "C") == sympy.ImmutableMatrix([[1, 0], [0, 2]])


def test_comments_semicolons_blank_lines_tabs_and_crlf():
    text = ("# leading comment\n\n"
            "model m  # trailing comment\n"
            "\tSe s = 1 ; R r = 2 ;; 1 j   # three statements\n"
            "  # a comment line\n\n"
            "  bond s -> j; bond j -> r\n"
            "end # done")
    for variant in (text, text.replace("\n", "\r\n")):
        model = bgc.load_text(variant, "t.bg")
        assert [e.name for e in model.elements] == ["s", "r", "j"]
        assert [(b.tail, b.head) for b in model.bonds] == [("s", "j"), ("j", "r")]
        assert model.element("r").span == Span("t.bg", 4, 13, 4, 20)


def test_keywords_are_names_where_a_name_is_expected():
    model = load("""\
        model m
          param at = 1
          param rising = 2
          Se s = at + rising
          R r = 1
          bond s -> r
        end
    """)
    assert relation(model, "s", "e") == S("at") + S("rising")


# ---- results and errors through the API -----------------------------------------------------


def test_load_text_reports_every_error_with_a_span():
    with pytest.raises(BgcError) as caught:
        load("""\
            model m
              Se s = x
              R r = y
              bond s -> q
            end
        """)
    diagnostics = caught.value.diagnostics
    assert [d.message for d in diagnostics] == ["undefined name 'x'", "undefined name 'y'",
                                                "bond to undefined node 'q'"]
    assert [(d.span.line, d.span.column) for d in diagnostics] == [(2, 10), (3, 9), (4, 13)]
    assert all(d.span.path == "test.bg" for d in diagnostics)


def test_syntax_errors_stop_before_the_names_are_checked():
    messages = errors("""\
        model m
          Se s = undefined_name
          R r = = 2
        end
    """)
    assert messages == ["unexpected '=', expected an expression"]


def test_errors_after_parsing_and_in_elaboration_are_reported_together():
    messages = errors("""\
        model m
          Se s = foo(1)
          R r = y
          bond s -> r
        end
    """)
    assert messages == ["unknown function 'foo'", "undefined name 'y'"]


def test_a_model_with_a_reserved_name_cannot_hide_the_time():
    assert errors("model m\n  param t = 1\nend\n") == ["'t' is reserved and cannot be declared"]


# ---- rendering ------------------------------------------------------------------------------


def test_render_shape_caret_and_aligned_gutter():
    text = "\n".join(f"line {i}" for i in range(1, 12))
    diagnostic = Diagnostic("something is wrong", Span("f.bg", 9, 6, 9, 7),
                            (Note("see here", Span("f.bg", 11, 1, 11, 5)), Note("a plain note")))
    assert render(diagnostic, {"f.bg": text}) == (
        "f.bg:9:6: error: something is wrong\n"
        "  9 | line 9\n"
        "    |      ^\n"
        "f.bg:11:1: note: see here\n"
        " 11 | line 11\n"
        "    | ^^^^\n"
        "note: a plain note")


def test_render_all_sorts_and_counts():
    error = BgcError([Diagnostic("second", Span("f.bg", 2, 1, 2, 2)), Diagnostic("first", Span("f.bg", 1, 1, 1, 2))])
    assert render_all(error, {}) == "f.bg:1:1: error: first\nf.bg:2:1: error: second\n2 errors generated.\n"


def test_render_survives_spans_outside_the_text():
    text = "one line"
    for span in (Span("f.bg", 5, 1, 5, 2), Span("f.bg", 1, 40, 1, 50), Span("f.bg", 1, 1, 3, 1),
                 Span("other.bg", 1, 1, 1, 2)):
        out = render(Diagnostic("m", span), {"f.bg": text})
        assert out.startswith(f"{span.path}:{span.line}:{span.column}: error: m")


# ---- no evaluation of user text -------------------------------------------------------------


#: The modules that read the user's text: not one sympify in them, even of a sympy object.
_FRONT_END = {"dsl.py", "expr.py", "units.py", "elaborate.py", "diagnostics.py", "ir.py", "_grammar.py"}


def _called_name(node: ast.Call) -> str:
    if isinstance(node.func, ast.Name):
        return node.func.id
    return node.func.attr if isinstance(node.func, ast.Attribute) else ""


def _is_text(node: ast.expr) -> bool:
    """A string literal, an f-string or a call of str(): text, which sympify would parse."""
    return (isinstance(node, ast.Constant) and isinstance(node.value, str)) or isinstance(node, ast.JoinedStr) or (
        isinstance(node, ast.Call) and _called_name(node) in ("str", "format", "join"))


def _offences(path: Path) -> list[str]:
    source = path.read_text(encoding="utf-8")
    where = path.relative_to(ROOT)
    found = []
    for number, line in enumerate(source.splitlines(), start=1):
        code = line.split("#")[0]
        if re.search(r"(?<![\w.])(eval|exec)\(|parse_expr\(", code) and not re.match(r"\s*def ", code):
            found.append(f"{where}:{number}: {line.strip()}")
        if path.name in _FRONT_END and "sympify(" in code:
            found.append(f"{where}:{number}: {line.strip()}")
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call):
            name = _called_name(node)
            if isinstance(node.func, ast.Name) and name in ("eval", "exec", "compile", "__import__"):
                found.append(f"{where}:{node.lineno}: call of {name}")
            if name in ("sympify", "parse_expr", "S") and node.args and _is_text(node.args[0]):
                found.append(f"{where}:{node.lineno}: {name} of text")
        if isinstance(node, ast.ImportFrom) and any(a.name == "parse_expr" for a in node.names):
            found.append(f"{where}:{node.lineno}: imports parse_expr")
    return found


def test_no_eval_exec_or_sympify_of_text_in_bgc():
    """Expressions are built by the transformer; no text reaches eval, exec, sympify or parse_expr.

    The front-end modules use no sympify at all; elsewhere in bgc a sympify of text is an error.
    """
    offences = [o for path in sorted((ROOT / "bgc").rglob("*.py")) for o in _offences(path)]
    assert offences == []


def test_the_eval_check_catches_offences(tmp_path):
    bad = tmp_path / "bgc" / "dsl.py"
    bad.parent.mkdir()
    bad.write_text("x = eval(text)\ny = sympy.sympify(v)\nz = sympy.sympify(f'{a}+1')\nclass F:\n"
                   "    def eval(cls, x):\n        return x\n", encoding="utf-8")
    global ROOT
    saved, ROOT = ROOT, tmp_path
    try:
        found = _offences(bad)
    finally:
        ROOT = saved
    assert found == ["bgc/dsl.py:1: x = eval(text)", "bgc/dsl.py:2: y = sympy.sympify(v)",
                     "bgc/dsl.py:3: z = sympy.sympify(f'{a}+1')", "bgc/dsl.py:1: call of eval",
                     "bgc/dsl.py:3: sympify of text"]
