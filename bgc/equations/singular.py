"""Is a linear block solvable?  Structural rank, then the matrix at random and at the model's values.

A torn linear loop ``A z = b`` that no value of anything makes solvable is an error in the model,
reported where it is written (two paths that cancel, a loop of transformers whose moduli multiply
to one, two controllers feeding each other with unit gain).  Three tests, cheapest first:

1. structure: the nonzero pattern of A has no perfect matching (``structurally_singular``);
2. every value: A is singular at two random points of its free symbols, so its determinant
   vanishes identically (a polynomial, or an analytic function, that is zero at random points
   is zero: the probability of hitting a root by chance is nil);
3. the model's values: A depends only on parameters and is singular at their given values.

Anything else (a matrix that is singular only for some states or times) is checked at run time
by the generated LU's pivot test (``ode.SINGULAR_PIVOT``).
"""

from __future__ import annotations

import math
import random
import warnings
from collections.abc import Mapping, Sequence

import numpy as np
import sympy

from .. import ode

__all__ = ["structurally_singular", "singular_everywhere", "singular_at", "evaluate", "RANDOM_TOLERANCE"]

#: At a random point, a pivot this small relative to the largest entry of the matrix means singular:
#: random values of order one keep a regular matrix far above it, and leave the rounding of terms
#: that cancel (a row that is zero for every value) far below.
RANDOM_TOLERANCE = 1e-9
_SEEDS = (20240601, 4711)
#: larger matrices are factored sparse (a torn network's matrix has a few entries per row)
SPARSE_FROM = 200


def structurally_singular(rows: Sequence[Mapping[int, sympy.Expr]]) -> list[int]:
    """The columns (unknowns) a maximum matching of the nonzero pattern leaves unmatched.

    ``rows`` holds the nonzero entries of each row by column."""
    n = len(rows)
    rows_of: list[list[int]] = [[] for _ in range(n)]
    for i, row in enumerate(rows):
        for j in row:
            rows_of[j].append(i)
    match_row: list[int | None] = [None] * n  # row -> column
    unmatched = []
    for column in range(n):  # a torn loop's own residuals sit on the diagonal: most match at once
        row = next((i for i in rows_of[column] if match_row[i] is None), None)
        if row is None:
            unmatched.append(column)
        else:
            match_row[row] = column
    for column in unmatched:
        _augment(column, rows_of, match_row, set())
    matched = {c for c in match_row if c is not None}
    return [j for j in range(n) if j not in matched]


def singular_everywhere(rows: Sequence[Mapping[int, sympy.Expr]]) -> bool:
    """Singular at two random points of all its free symbols (its determinant vanishes identically)."""
    symbols = sorted(set().union(*(e.free_symbols for row in rows for e in row.values())), key=str)
    for seed in _SEEDS:
        rng = random.Random(seed)
        point = {s: rng.uniform(0.5, 1.5) for s in symbols}
        evaluated = evaluate(rows, point)
        if evaluated is None or not singular_at(*evaluated, tolerance=RANDOM_TOLERANCE):
            return False
    return True


def evaluate(rows: Sequence[Mapping[int, sympy.Expr]],
             values: Mapping[sympy.Symbol, float]) -> tuple[np.ndarray, np.ndarray] | None:
    """The matrix of ``rows`` as floats at ``values``, and the magnitude of each row: the largest sum
    of the absolute values of the terms an entry adds up (what is left of terms that cancel exactly
    is rounding against it).  None if an entry has no finite real value there."""
    out = np.zeros((len(rows), len(rows)))
    scale = np.zeros(len(rows))
    memo: dict = {}
    for i, row in enumerate(rows):
        for j, entry in row.items():
            value = _value(entry, values, memo)
            if value is None or not all(np.isfinite(value)):
                return None
            out[i, j] = value[0]
            scale[i] = max(scale[i], value[1])
    return out, scale


def singular_at(values: np.ndarray, scale: np.ndarray | None = None, tolerance: float = ode.SINGULAR_PIVOT) -> bool:
    """The generated code's test: LU with partial pivoting meets a pivot at most ``tolerance`` times
    the largest entry of its row as it was before elimination (or ``scale``, each row's magnitude).
    LAPACK's factorisation (``scipy.linalg.lu_factor``) pivots alike; its row interchanges carry the
    row scales along."""
    a = np.array(values, dtype=float)
    if a.size == 0:
        return False
    scale = np.max(np.abs(a), axis=1) if scale is None else np.array(scale, dtype=float)
    if np.any(scale == 0):
        return True
    if len(a) > SPARSE_FROM:
        return _sparse_singular(a, scale, tolerance)
    from scipy.linalg import lu_factor

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # LAPACK's own warning about an exactly singular factor
        lu, pivots = lu_factor(a, check_finite=False)
    for k, p in enumerate(pivots):
        scale[[k, p]] = scale[[p, k]]
    return bool(np.any(np.abs(np.diag(lu)) <= tolerance * scale))


def _sparse_singular(a: np.ndarray, scale: np.ndarray, tolerance: float) -> bool:
    """``singular_at`` of a large sparse matrix: SuperLU with partial pivoting (a column order that
    keeps the fill small, any row in a column allowed as its pivot), each pivot against its row."""
    from scipy.sparse import csc_matrix
    from scipy.sparse.linalg import splu

    try:
        lu = splu(csc_matrix(a), permc_spec="COLAMD", diag_pivot_thresh=1.0)
    except RuntimeError:  # "Factor is exactly singular"
        return True
    position = np.empty(len(scale))
    position[lu.perm_r] = scale  # row i of a is row perm_r[i] of L U
    return bool(np.any(np.abs(lu.U.diagonal()) <= tolerance * position))


# ---- helpers --------------------------------------------------------------------------------

_FLOAT_FUNCTIONS = {sympy.sin: math.sin, sympy.cos: math.cos, sympy.tan: math.tan, sympy.exp: math.exp,
                    sympy.sinh: math.sinh, sympy.cosh: math.cosh, sympy.tanh: math.tanh, sympy.atan: math.atan}


def _value(expr: sympy.Basic, values: Mapping[sympy.Symbol, float], memo: dict) -> tuple[float, float] | None:
    """``expr`` at ``values`` in floating point, with its magnitude (the sum of the absolute values
    of the terms of every sum in it): arithmetic and the common functions directly (a block has
    thousands of small entries), anything else through sympy's evalf."""
    if expr in memo:
        return memo[expr]
    result = _float(expr, values, memo)
    memo[expr] = result
    return result


def _float(expr, values, memo) -> tuple[float, float] | None:
    try:
        if expr.is_Symbol:
            return (float(values[expr]), abs(float(values[expr]))) if expr in values else None
        if expr.is_Number:
            return float(expr), abs(float(expr))
        args = [_value(a, values, memo) for a in expr.args]
        if any(a is None for a in args):
            return None
        if expr.is_Add:
            return math.fsum(v for v, _ in args), math.fsum(m for _, m in args)
        if expr.is_Mul:
            return math.prod(v for v, _ in args), math.prod(m for _, m in args)
        if expr.is_Pow:
            (base, size), (exponent, _) = args
            if not (base > 0 or float(exponent).is_integer()):
                return None
            value = base ** exponent
            return value, (size ** exponent if exponent >= 0 else abs(value))
        if expr.func in _FLOAT_FUNCTIONS:
            value = _FLOAT_FUNCTIONS[expr.func](*(v for v, _ in args))
            return value, abs(value)
        value = complex(expr.xreplace({s: sympy.Float(values[s], 20) for s in expr.free_symbols}).evalf(20))
        return (value.real, abs(value.real)) if value.imag == 0 else None
    except (TypeError, ValueError, ArithmeticError, KeyError, OverflowError):
        return None


def _augment(column: int, rows_of: list[list[int]], match_row: list[int | None], seen: set[int]) -> bool:
    """Kuhn's augmenting path from ``column`` (iterative: large loops exceed the recursion limit)."""
    stack = [(column, iter(rows_of[column]))]
    path: list[tuple[int, int]] = []  # (column, row) tentatively matched along the path
    while stack:
        col, rows = stack[-1]
        advanced = False
        for row in rows:
            if row in seen:
                continue
            seen.add(row)
            path.append((col, row))
            if match_row[row] is None:
                for c, r in path:
                    match_row[r] = c
                return True
            stack.append((match_row[row], iter(rows_of[match_row[row]])))
            advanced = True
            break
        if not advanced:
            stack.pop()
            if path:
                path.pop()
    return False
