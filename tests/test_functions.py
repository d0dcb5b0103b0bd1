"""Every function means the same on every target: scalar Python, NumPy and C agree at the edges.

One hand-built system has an output for every entry of ``bgc.functions.MEANINGS`` (and for the
special powers: square root, cube root, reciprocal square root, squares), each a function of the
parameters a, b, c.  Its generated Python module and its compiled C are evaluated at every
combination of edge arguments -- infinities, the largest doubles, negative bases, signed zeros,
a subnormal, NaN -- and must give the same doubles: NaN where the other gives NaN, the same
infinity, the same sign of zero.  Scalar Python and C call the same C library, so they must agree
to the bit; NumPy has its own transcendental functions and may differ from it in the last two
bits (4 ulp allowed), but never in NaN, infinity or the sign of a zero.  Then a few values are
checked against what ``bgc.functions`` says they are (the error cases are NaN).
"""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest
import sympy
from test_codegen_systems import S, _der, _output, _param, _state, _system

from bgc.build import load_backend
from bgc.expr import limit, pulse, pwm, ramp, step
from bgc.functions import MEANINGS, helper_definitions

A, B, C = S("a"), S("b"), S("c")
INF, NAN = math.inf, math.nan
#: The arguments tried: both infinities, the largest and a subnormal double, negative and positive
#: numbers (whole, half and not), both zeros, values past exp's and sinh's overflow, NaN.
EDGES = (-INF, -1e308, -710.0, -2.5, -2.0, -1.0, -0.5, -0.0, 0.0, 5e-324, 0.5, 1.0, 2.0, 3.0, 710.0, 1e308,
         INF, NAN)

#: output name -> (expression, the table entries it exercises)
CASES = {
    "div": (A / B, "div"),
    "reciprocal": (1 / A, "div"),
    "pow": (A**B, "pow"),
    "cube_root": (A ** sympy.Rational(1, 3), "pow"),
    "square": (A**2, "pow"),
    "inverse_square": (A**-2, "pow"),
    "three_halves": (A ** sympy.Rational(3, 2), "pow"),
    "sqrt": (sympy.sqrt(A), "sqrt"),
    "inverse_sqrt": (1 / sympy.sqrt(A), "sqrt div"),
    "exp": (sympy.exp(A), "exp"),
    "log": (sympy.log(A), "log"),
    "sin": (sympy.sin(A), "sin"),
    "cos": (sympy.cos(A), "cos"),
    "tan": (sympy.tan(A), "tan"),
    "asin": (sympy.asin(A), "asin"),
    "acos": (sympy.acos(A), "acos"),
    "atan": (sympy.atan(A), "atan"),
    "atan2": (sympy.atan2(A, B), "atan2"),
    "sinh": (sympy.sinh(A), "sinh"),
    "cosh": (sympy.cosh(A), "cosh"),
    "tanh": (sympy.tanh(A), "tanh"),
    "abs": (sympy.Abs(A), "abs"),
    "sign": (sympy.sign(A), "sign"),
    "min": (sympy.Min(A, B), "min"),
    "min3": (sympy.Min(A, B, C), "min"),
    "max": (sympy.Max(A, B), "max"),
    "limit": (limit(A, B, C), "limit"),
    "step": (step(A), "step"),
    "ramp": (ramp(A), "ramp"),
    "pulse": (pulse(A, B, C), "pulse"),
    "pwm": (pwm(A, B, C), "pwm"),
    "piecewise": (sympy.Piecewise((A, B > 0), (C, True)), "piecewise"),
    "heaviside": (sympy.Heaviside(A), "heaviside"),
    "mod": (sympy.Mod(A, B), "mod"),
    "floor": (sympy.floor(A), "floor"),
    "ceiling": (sympy.ceiling(A), "ceiling"),
    "dirac": (sympy.DiracDelta(A) + B, "DiracDelta"),
}
NAMES = tuple(CASES)
#: Which arguments each case reads: only those are varied, the others stay at 1.
ARITY = {name: 1 + (B in expr.free_symbols) + (C in expr.free_symbols) for name, (expr, _) in CASES.items()}


def functions_system():
    return _system(
        "functions", [_state("q", None, "a state, so that the model has one", 1)],
        [_param("a", 1.0), _param("b", 1.0), _param("c", 1.0)], [], [_der("q", -S("q"), "der(q) = -q")],
        [_output(name, expr) for name, (expr, _) in CASES.items()])


@pytest.fixture(scope="module")
def backends(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    system = functions_system()
    return load_backend(system, "python", cache_dir=cache), load_backend(system, "c", cache_dir=cache)


def test_every_meaning_is_exercised():
    exercised = {entry for _, entries in CASES.values() for entry in entries.split()}
    assert exercised == {m.name for m in MEANINGS}


def _arguments():
    """Every (a, b, c) the cases need, as indices into EDGES: all triples, for the cases of three arguments
    (indices, because -0.0 == 0.0 and NaN != NaN would merge and split triples of values)."""
    return list(itertools.product(range(len(EDGES)), repeat=3))


def _same(x: float, y: float) -> bool:
    """The same double: both NaN, or equal with the same sign (of a zero, too)."""
    if math.isnan(x) or math.isnan(y):
        return math.isnan(x) and math.isnan(y)
    return x == y and math.copysign(1.0, x) == math.copysign(1.0, y)


def _close(x: float, y: float, ulps: int = 4) -> bool:
    """Within ``ulps`` units in the last place, and exactly the same where either is not finite or 0."""
    if not (math.isfinite(x) and math.isfinite(y)) or x == 0 or y == 0:
        return _same(x, y)
    return math.copysign(1.0, x) == math.copysign(1.0, y) and abs(x - y) <= ulps * math.ulp(max(abs(x), abs(y)))


def _evaluate(backends):
    """(arguments, scalar Python, NumPy, C) for every argument triple, each an array over NAMES."""
    python, c = backends
    x, modes = [1.0], []
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the scalar Python with Python floats: no warning, no exception
        for abc in _arguments():
            p = [EDGES[i] for i in abc]
            scalar = python.outputs(0.0, x, [], p, modes)
            with np.errstate(all="ignore"):  # NumPy warns of what it computes: NaN and infinities
                vector = python.outputs_vectorized(0.0, np.array([[1.0]]), [], np.array(p), np.array([]))[:, 0]
            rows.append((abc, scalar, vector, c.outputs(0.0, np.array(x), [], np.array(p), np.array([]))))
    return rows


@pytest.fixture(scope="module")
def values(backends):
    return _evaluate(backends)


@pytest.mark.parametrize("name", NAMES)
def test_python_and_c_agree_at_the_edges(values, name):
    k = NAMES.index(name)
    arity = ARITY[name]
    seen = set()
    for abc, scalar, vector, c in values:
        key = abc[:arity]
        if key in seen:
            continue
        seen.add(key)
        where = f"{name}{tuple(EDGES[i] for i in key)}"
        assert _same(scalar[k], c[k]), f"{where}: Python {scalar[k]!r}, C {c[k]!r}"
        assert _close(vector[k], c[k]), f"{where}: NumPy {vector[k]!r}, C {c[k]!r}"
    assert len(seen) == len(EDGES) ** arity


def test_python_with_numpy_scalars_agrees_too(backends):
    """Parameters read from a numpy array are numpy scalars: the same values (numpy warns where it makes
    a NaN or an infinity, as it does in any arithmetic of numpy scalars; that is not an exception)."""
    python, c = backends
    with np.errstate(all="ignore"):
        for abc in itertools.product(EDGES, repeat=2):
            p = np.array([*abc, 0.5])
            scalar, compiled = python.outputs(0.0, np.ones(1), [], p, np.zeros(0)), c.outputs(0.0, np.ones(1), [], p,
                                                                                        np.zeros(0))
            for k, name in enumerate(NAMES):
                assert _same(scalar[k], compiled[k]), f"{name}{tuple(p)}: Python {scalar[k]!r}, C {compiled[k]!r}"


@pytest.mark.parametrize("name, a, b, c, expected", [
    ("div", 1.0, 0.0, 1.0, INF), ("div", -1.0, 0.0, 1.0, -INF), ("div", 1.0, -0.0, 1.0, -INF),
    ("div", 0.0, 0.0, 1.0, NAN),
    ("cube_root", -8.0, 1.0, 1.0, NAN), ("cube_root", 8.0, 1.0, 1.0, 2.0), ("pow", -8.0, 0.5, 1.0, NAN),
    ("pow", 0.0, -1.0, 1.0, INF), ("pow", -0.0, -1.0, 1.0, -INF), ("pow", NAN, 0.0, 1.0, 1.0),
    ("square", 1e200, 1.0, 1.0, INF), ("inverse_square", 0.0, 1.0, 1.0, INF),
    ("sqrt", -1.0, 1.0, 1.0, NAN), ("log", 0.0, 1.0, 1.0, -INF), ("log", -1.0, 1.0, 1.0, NAN),
    ("exp", 710.0, 1.0, 1.0, INF), ("sin", INF, 1.0, 1.0, NAN), ("asin", 2.0, 1.0, 1.0, NAN),
    ("atan2", 0.0, 0.0, 1.0, 0.0), ("atan2", 0.0, -0.0, 1.0, math.pi),
    ("sign", 0.0, 1.0, 1.0, 0.0), ("sign", NAN, 1.0, 1.0, NAN), ("step", 0.0, 1.0, 1.0, 1.0),
    ("step", -0.0, 1.0, 1.0, 1.0), ("step", NAN, 1.0, 1.0, NAN),
    ("min", NAN, 1.0, 1.0, NAN), ("min", 1.0, NAN, 1.0, NAN), ("max", 2.0, NAN, 1.0, NAN),
    ("limit", 5.0, 2.0, 1.0, NAN), ("limit", NAN, 0.0, 1.0, NAN), ("limit", 5.0, 0.0, 1.0, 1.0),
    ("pulse", 1.5, 1.0, 2.0, 1.0), ("pulse", 2.0, 1.0, 2.0, 0.0), ("pulse", 1.5, 2.0, 1.0, NAN),
    ("pwm", 0.25, 1.0, 0.5, 1.0), ("pwm", 0.75, 1.0, 0.5, 0.0), ("pwm", -0.75, 1.0, 0.5, 1.0),
    ("pwm", 0.25, 0.0, 0.5, NAN), ("pwm", 0.25, -1.0, 0.5, NAN), ("pwm", INF, 1.0, 0.5, NAN),
    ("mod", 1.0, 0.0, 1.0, NAN), ("mod", -1.0, 3.0, 1.0, 2.0), ("floor", -0.0, 1.0, 1.0, -0.0),
    ("ceiling", -0.5, 1.0, 1.0, -0.0), ("heaviside", 0.0, 1.0, 1.0, 0.5),
])
def test_the_values_the_table_defines(backends, name, a, b, c, expected):
    """A few edges as ``bgc.functions`` words them, on both backends."""
    for model in backends:
        value = model.outputs(0.0, np.ones(1), [], np.array([a, b, c]), np.zeros(0))[NAMES.index(name)]
        assert _same(float(value), expected), f"{type(model).__name__} {name}({a}, {b}, {c}) = {value!r}"


def test_helpers_are_defined_once_per_target():
    """The helper texts come from the table: every target gets a definition for every helper it calls."""
    for target, prefix in (("python", "def _bgc_"), ("numpy", "def _bgc_v"), ("c", "static inline double bgc_")):
        texts = helper_definitions({m.name for m in MEANINGS}, target)
        assert texts and all(prefix in text for text in texts)
        assert len({text.split("(")[0] for text in texts}) == len(texts)
