"""Property test of the front end: whatever the text, bgc returns a model or raises its own error.

Hypothesis feeds ``bgc.load_text`` four kinds of text: soups of the language's tokens, valid
models with random damage (characters and lines deleted, duplicated, swapped, tokens inserted),
valid models with words swapped for other words of the model, and models assembled from random
statements; the last two get past the parser and exercise the name, structure and parameter
checks.  Any exception other than ``BgcError`` is a bug in bgc, and so is a diagnostic without a
place in the file or one that cannot be rendered.
"""

from __future__ import annotations

import re
from pathlib import Path

from fuzz_strategies import check_located, expressions, fuzz_settings
from hypothesis import given
from hypothesis import strategies as st

import bgc
from bgc import ir
from bgc.diagnostics import BgcError, render_all

ROOT = Path(__file__).resolve().parent.parent
PATH = "fuzz.bg"

#: Valid models to damage: every construct of the language appears in one of them.
VALID = [
    """\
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

model plant "every construct"
  param k = 2 [N/m] "stiffness"
  param m = 0.5 [kg]; param b = k / 4 [N*s/m]
  input u_in = 1 [V] "drive"
  Se src = 10
  MSe drive: e = u_in * step(t - 1)
  MSf msf: f = ramp(t) + pulse(1, 2) + pwm(0.1, 0.5)
  C spring = 1/k
  I mass = m
  R damper = b
  TF gear = 3
  MGY mgy: r = k * spring.q
  C(2) crystal: e1 = q1/1 - q2/2,
                e2 = -q1/2 + q2/3
  MTF[2] rot: m = [[cos(th), -sin(th)], [sin(th), cos(th)]]
  0 j0; 1 j1
  0[2] ra; 1[2] rb
  SS r1: e = mass.p
  tank T1: A = 2, u = 0.5
  signal err = 1 - spring.e [N] "error"
  der(th) = mass.f
  init th = pi/2
  mode sw = 0 "switch"
  when rising(mass.f - 1) if sw == 0 and not k > 3: sw = 1, reinit mass.p = 0
  when at(2.5): sw = 0
  bond src -> j1
  bond j1 ->| mass
  bond j1 |-> spring
  bond named: j1 -> damper
  bond j1 -> gear
  bond gear -> j0
  bond j0 -> T1.inlet
  bond drive -> j1
  bond msf -> j0
  bond mgy.1 -> j0
  bond j1 -> mgy.2
  bond j0 -> crystal.1
  bond j1 -> crystal.2
  bond[2] ra -> rot
  bond[2] rot -> rb
  bond r1 -> j1
  output x = spring.q [m] "position", v = mass.f
end
""",
    (ROOT / "models" / "shunt_motor.bg").read_text(encoding="utf-8")
    if (ROOT / "models" / "shunt_motor.bg").exists() else "model m\nend\n",
] + [p.read_text(encoding="utf-8") for p in sorted((ROOT / "tests" / "errors").glob("*.bg"))
     if p.name != "not_utf8.bg"]

VOCABULARY = [
    "model", "end", "param", "input", "signal", "der", "init", "mode", "port", "output", "bond", "when",
    "rising", "falling", "crossing", "at", "if", "reinit", "import", '"lib/none.bg"', "->", "->|", "|->",
    "=", ":", ",", ";", "(", ")", "[", "]", "[V]", "[]", "[kg/m^3]", "[%]", "[-]", "[m/]", "+", "-", "*",
    "/", "^", "**", "<", "<=", "==", "!=", "and", "or", "not", ".", "\n", "\n", "\n", " ", "0", "1", "2",
    "2.5e3", ".5", "1e400", "x", "y", "j", "C", "I", "R", "TF", "GY", "MTF", "MGY", "Se", "Sf", "MSe", "SS",
    "De", "t", "pi", "e", "f", "q", "p", "e1", "q2", "sin", "step", "diag", "piecewise", "limit", "foo",
    "C1.q", "m.1", "T1.inlet", '"desc"', "# note\n", "\\\n", "\t", "$", '"', "_x", "cse_0", "\r\n", "\x0c",
]

_NAMES = ["a", "b", "c", "j0", "j1", "x", "sub", "T1", "e", "f", "q", "p", "m", "t", "pi", "C", "r", "q1"]
_KINDS = ["Se", "Sf", "MSe", "MSf", "C", "I", "R", "TF", "GY", "MTF", "MGY", "0", "1", "De", "Df", "SS",
          "sub", "top", "XX"]
_FUNCTIONS = ["abs", "sign", "sqrt", "exp", "log", "sin", "atan2", "min", "max", "limit", "step", "ramp",
              "pulse", "pwm", "piecewise", "diag", "foo"]


# ---- strategies -----------------------------------------------------------------------------


token_soup = st.lists(st.sampled_from(VOCABULARY), max_size=60).map(" ".join)
wrapped_soup = token_soup.map(lambda body: f"model m\n{body}\nend\n")


@st.composite
def damaged_models(draw) -> str:
    """A valid (or nearly valid) model with a few random edits."""
    text = draw(st.sampled_from(VALID))
    for _ in range(draw(st.integers(1, 4))):
        text = _damage(draw, text)
    return text


def _damage(draw, text: str) -> str:
    lines = text.split("\n")
    how = draw(st.sampled_from(["delete line", "duplicate line", "swap lines", "delete", "duplicate",
                                "swap", "insert", "truncate"]))
    if how.endswith("line") or how == "swap lines":
        i, j = draw(st.integers(0, len(lines) - 1)), draw(st.integers(0, len(lines) - 1))
        if how == "delete line":
            del lines[i]
        elif how == "duplicate line":
            lines.insert(i, lines[i])
        else:
            lines[i], lines[j] = lines[j], lines[i]
        return "\n".join(lines)
    if not text:
        return draw(st.sampled_from(VOCABULARY))
    i = draw(st.integers(0, len(text) - 1))
    if how == "delete":
        return text[:i] + text[i + 1:]
    if how == "duplicate":
        return text[:i] + text[i] + text[i:]
    if how == "swap":
        return text[:i] + text[i + 1:i + 2] + text[i] + text[i + 2:]
    if how == "truncate":
        return text[:i]
    return text[:i] + draw(st.sampled_from(VOCABULARY)) + text[i:]


_WORD = re.compile(r"[A-Za-z_][A-Za-z_0-9]*|[0-9]+")


@st.composite
def renamed_models(draw) -> str:
    """A valid model with some words replaced by other words of it: still parses, fails later."""
    text = draw(st.sampled_from(VALID[:2]))
    words = sorted(set(_WORD.findall(text))) + _KINDS
    for _ in range(draw(st.integers(1, 3))):
        spots = list(_WORD.finditer(text))
        spot = spots[draw(st.integers(0, len(spots) - 1))]
        text = text[:spot.start()] + draw(st.sampled_from(words)) + text[spot.end():]
    return text


@st.composite
def assembled_models(draw) -> str:
    """Models put together from random, mostly well-formed statements: they reach elaboration."""
    names = draw(st.sampled_from([["top"], ["sub", "top"]]))
    return "".join(f"model {name}\n" + "".join(f"  {draw(_statement(names))}\n"
                                               for _ in range(draw(st.integers(0, 12)))) + "end\n"
                   for name in names)


def _ref():
    base = st.sampled_from(_NAMES)
    dotted = st.tuples(base, st.sampled_from(_NAMES + ["1", "2", "inlet"])).map(".".join)
    return st.one_of(base, base, dotted)


def _expression():
    leaves = st.one_of(_ref(), st.sampled_from(["0", "1", "2.5", "1e-3", "t", "pi"]))
    return expressions(leaves, _FUNCTIONS)


def _statement(model_names: list[str]):
    name, ref, expr = st.sampled_from(_NAMES), _ref(), _expression()
    unit = st.sampled_from(["", "", " [V]", " [kg/m^3]", " [-]", " [foo]", " [m^-2]", " [*]"])
    end = st.one_of(st.sampled_from(_NAMES), st.tuples(st.sampled_from(_NAMES),
                                                       st.sampled_from(["1", "2", "3", "inlet"])).map(".".join))
    kind = st.sampled_from(_KINDS + model_names)
    size = st.sampled_from(["", "", "", "[2]", "(2)", "[0]"])
    body = st.one_of(st.just(""), expr.map(lambda e: f" = {e}"),
                     st.lists(st.tuples(name, expr), min_size=1, max_size=3).map(
                         lambda rs: ": " + ", ".join(f"{v} = {e}" for v, e in rs)))
    arrow = st.sampled_from(["->", "->|", "|->"])
    trigger = st.sampled_from(["rising", "falling", "crossing", "at"])
    action = st.one_of(st.tuples(ref, expr).map(lambda a: f"{a[0]} = {a[1]}"),
                       st.tuples(ref, expr).map(lambda a: f"reinit {a[0]} = {a[1]}"))
    return st.one_of(
        st.tuples(name, expr, unit).map(lambda s: f"param {s[0]} = {s[1]}{s[2]}"),
        st.tuples(name, unit).map(lambda s: f"input {s[0]}{s[1]}"),
        st.tuples(name, expr).map(lambda s: f"signal {s[0]} = {s[1]}"),
        st.tuples(name, expr).map(lambda s: f"der({s[0]}) = {s[1]}"),
        st.tuples(ref, expr).map(lambda s: f"init {s[0]} = {s[1]}"),
        st.tuples(name, expr).map(lambda s: f"mode {s[0]} = {s[1]}"),
        st.tuples(name, end).map(lambda s: f"port {s[0]} = {s[1]}"),
        st.tuples(name, expr, unit).map(lambda s: f"output {s[0]} = {s[1]}{s[2]}"),
        st.tuples(end, arrow, end).map(lambda s: f"bond {s[0]} {s[1]} {s[2]}"),
        st.tuples(trigger, expr, st.lists(action, min_size=1, max_size=2)).map(
            lambda s: f"when {s[0]}({s[1]}): {', '.join(s[2])}"),
        st.tuples(kind, size, name, body).map(lambda s: f"{s[0]}{s[1]} {s[2]}{s[3]}"),
        st.tuples(kind, size, name, body).map(lambda s: f"{s[0]}{s[1]} {s[2]}{s[3]}"),
    )


texts = st.one_of(token_soup, wrapped_soup, damaged_models(), damaged_models(), renamed_models(),
                  assembled_models())


# ---- the property ---------------------------------------------------------------------------


@fuzz_settings(300)
@given(text=texts)
def test_front_end_returns_a_model_or_raises_bgc_error(text: str):
    try:
        model = bgc.load_text(text, PATH)
    except BgcError as error:
        check_located(error, text, PATH)
        rendered = render_all(error, {PATH: text})
        assert rendered.startswith(f"{error.diagnostics[0].span.path}:")
        assert rendered.endswith("generated.\n")
    else:
        assert isinstance(model, ir.Model)
        assert all(isinstance(e.kind, ir.ElementKind) for e in model.elements)


def test_the_samples_are_valid_models():
    """The damaged samples start from models that load, so damage is what the property tests."""
    for text in VALID[:2]:
        assert isinstance(bgc.load_text(text, PATH), ir.Model)
