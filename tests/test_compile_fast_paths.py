"""The compiler's fast paths give exactly what the sympy calls they replace give.

Each shortcut taken for the speed of large models (issue 7) is compared with the plain sympy
computation on every expression of every chapter model, of the test models and of the benchmark
families (at a size where the names of cells sort differently from their numbers):

- the substitution of every step into the next, done once per shape of expression
  (``bgc/equations/shapes.py``), with plain ``xreplace``; and the generated files of the
  benchmark families with the shapes switched off, byte for byte;
- ``derivative`` (``bgc/equations/derivative.py``) with ``sympy.diff``, and the Jacobian of
  ``derive`` (fast derivatives, computed once per shape of row) with the one of full
  substitution, ``sympy.diff`` and ``drop_deltas``, entry by entry, as expressions (``srepr``);
- ``ordered_terms`` with ``Expr.as_ordered_terms``, ``sstr`` with ``sympy.sstr``;
- the printers' shortcut for symbols and junction sums with ``doprint``, and the scalar Python
  text reused for the NumPy printer with the NumPy printer's own.
"""

from __future__ import annotations

import glob
from pathlib import Path

import pytest
import sympy

from benchmarks import families
from bgc.causality import assign_causality
from bgc.codegen import compile_system
from bgc.codegen.names import build_names
from bgc.codegen.printers import BgcCPrinter, BgcNumPyPrinter, BgcPythonPrinter, plain_arithmetic, print_expression
from bgc.elaborate import load_text
from bgc.equations import _full_substitution, derive, shapes
from bgc.equations.derivative import derivative
from bgc.equations.index import drop_deltas
from bgc.ode import AssignKind, Assignment, LinearBlock
from bgc.pipeline import compile_file
from bgc.printing import ordered_terms, sstr

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted(glob.glob(str(ROOT / "models" / "*.bg"))) + [
    str(ROOT / "tests" / "models" / f"{name}.bg") for name in ("clutch_switched", "residual_sinks", "two_mass")]
FAMILY_SIZE = 12


def _systems():
    for path in FILES:
        yield Path(path).stem, compile_file(path)
    for family in ("chain", "rc_ladder", "tanks"):
        text = getattr(families, family)(FAMILY_SIZE)
        yield family, derive(assign_causality(load_text(text, f"{family}.bg")))


SYSTEMS = dict(_systems())


def _expressions(system):
    for step in system.steps:
        if isinstance(step, Assignment):
            yield step.rhs
        elif isinstance(step, LinearBlock):
            yield from (e for row in step.matrix for e in row)
            yield from step.rhs
        else:
            yield from step.residuals
            yield from (e for row in step.jacobian for e in row)
    yield from (d.rhs for d in system.derivatives)
    yield from (o.rhs for o in system.outputs)
    yield from (c.rhs for c in system.constants)
    yield from (e for _, _, e in system.jacobian or ())
    for event in system.events:
        yield event.function
        if event.guard is not None:
            yield event.guard


def _plain_substitution(system):
    """Every assigned quantity in states, parameters, modes, inputs and t, by plain xreplace."""
    full = {}
    for step in system.steps:
        if not isinstance(step, Assignment):
            return None
        if step.kind is not AssignKind.INPUT:
            full[step.target] = step.rhs.xreplace(full)
    return full


def _reference_jacobian(system):
    full = _plain_substitution(system)
    position = {s.symbol: j for j, s in enumerate(system.states)}
    entries = []
    for i, der in enumerate(system.derivatives):
        expr = der.rhs.xreplace(full)
        for s in sorted(expr.free_symbols & position.keys(), key=lambda x: position[x]):
            entry = drop_deltas(sympy.diff(expr, s))
            if entry != 0:
                entries.append((i, position[s], entry))
    return entries


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_jacobian_is_the_one_of_sympy_diff(name):
    system = SYSTEMS[name]
    if system.jacobian is None:
        pytest.skip("no analytic Jacobian (implicit blocks)")
    expected = _reference_jacobian(system)
    assert [(i, j) for i, j, _ in system.jacobian] == [(i, j) for i, j, _ in expected]
    for (i, j, got), (_, _, want) in zip(system.jacobian, expected, strict=True):
        assert sympy.srepr(got) == sympy.srepr(want), (name, i, j)


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_substitution_by_shape_is_xreplace(name):
    expected = _plain_substitution(SYSTEMS[name])
    got = _full_substitution(list(SYSTEMS[name].steps))
    assert (got is None) == (expected is None)
    for target, value in (expected or {}).items():
        assert sympy.srepr(got[target]) == sympy.srepr(value), (name, target)


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_derivative_is_sympy_diff(name):
    """In every symbol (states, parameters, modes, t) of each right-hand side and event function."""
    system = SYSTEMS[name]
    full = _plain_substitution(system) or {}
    rows = {e.xreplace(full) for e in [d.rhs for d in system.derivatives] + [e.function for e in system.events]}
    for expr in sorted(rows, key=sympy.default_sort_key):
        for x in sorted(expr.free_symbols, key=str):
            assert sympy.srepr(derivative(expr, x)) == sympy.srepr(sympy.diff(expr, x)), (name, expr, x)


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_term_order_and_text_are_sympys(name):
    for expr in _expressions(SYSTEMS[name]):
        for node in sympy.preorder_traversal(expr):
            if isinstance(node, sympy.Add):
                assert ordered_terms(node) == node.as_ordered_terms(), node
        assert sstr(expr) == sympy.sstr(expr)


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_printer_shortcuts_print_what_doprint_prints(name):
    system = SYSTEMS[name]
    identifiers = dict(build_names(system).identifiers)
    python, numpy_printer, c = BgcPythonPrinter(identifiers), BgcNumPyPrinter(identifiers), BgcCPrinter(identifiers)
    for expr in _expressions(system):
        if expr.free_symbols - {sympy.Symbol(n, real=True) for n in identifiers}:
            continue  # block-internal names; printed after CSE
        for printer in (python, numpy_printer, c):
            assert print_expression(printer, expr, "test") == printer.doprint(expr)
        if plain_arithmetic(expr):
            assert numpy_printer.doprint(expr) == python.doprint(expr)


@pytest.mark.parametrize("family", ["chain", "rc_ladder", "tanks"])
def test_generated_code_is_the_same_without_shapes(family, monkeypatch):
    """Renaming by shape (and sharing assumptions between renamed copies) changes nothing."""
    text = getattr(families, family)(3 * FAMILY_SIZE)
    with_shapes = compile_system(derive(assign_causality(load_text(text, f"{family}.bg"))), "all")
    monkeypatch.setattr(shapes, "ENABLED", False)
    without = compile_system(derive(assign_causality(load_text(text, f"{family}.bg"))), "all")
    assert with_shapes == without
