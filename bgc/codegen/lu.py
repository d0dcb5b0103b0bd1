"""A small linear block's LU with partial pivoting, unrolled into straight-line code.

For a block of at most ``UNROLL_LIMIT`` unknowns the loops of the generated band solver
(``bgc_lu_solve`` in C, ``_bgc_solve`` in Python) cost more than the arithmetic: a torn loop of
one or two tearing variables would run several times slower than its symbolic solution.  Here the
same algorithm -- each row's largest entry as its scale, the first largest pivot of each column,
the singularity test against the scale, elimination and back substitution in the same order -- is
written out for the block's size, on local variables ``bgc_a_<i>_<j>``, ``bgc_b_<i>``,
``bgc_s_<i>``, with the row interchanges as branches.  It gives the loop's results bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["UNROLL_LIMIT", "unrolled_solve"]

#: blocks of at most this many unknowns are unrolled
UNROLL_LIMIT = 3


def unrolled_solve(matrix: Sequence[Sequence[str]], vector: Sequence[str], targets: Sequence[str], c: bool,
                   tolerance: str, fail: str) -> tuple[str, ...]:
    """Lines (indented relative to the block) that solve ``matrix @ targets = vector``.

    ``matrix`` and ``vector`` are printed entries ("0.0" for zeros); ``tolerance`` the printed
    singularity tolerance; ``fail`` the statement that reports a singular block."""
    n = len(vector)
    w = _Writer(c)
    for i in range(n):
        for j in range(n):
            w.declare(_a(i, j), matrix[i][j])
    for i in range(n):
        w.declare(_b(i), vector[i])
    for i in range(n):
        w.declare(_s(i), _largest([f"{w.abs}({_a(i, j)})" for j in range(n)], c))
    for k in range(n):
        _pivot(w, k, n)
        w.block(f"not {w.abs}({_a(k, k)}) > {tolerance} * {_s(k)}" if not c else
                f"!({w.abs}({_a(k, k)}) > {tolerance} * {_s(k)})", [fail])
        for i in range(k + 1, n):
            w.factor(i, k, n)
    for i in reversed(range(n)):
        terms = "".join(f" - {_a(i, j)} * {_b(j)}" for j in range(i + 1, n))
        w.assign(_b(i), f"({_b(i)}{terms}) / {_a(i, i)}" if terms else f"{_b(i)} / {_a(i, i)}")
    for i, target in enumerate(targets):
        w.assign(target, _b(i))
    return tuple(w.lines)


# ---- helpers --------------------------------------------------------------------------------


def _a(i: int, j: int) -> str:
    return f"bgc_a_{i}_{j}"


def _b(i: int) -> str:
    return f"bgc_b_{i}"


def _s(i: int) -> str:
    return f"bgc_s_{i}"


def _largest(values: list[str], c: bool) -> str:
    """The largest of ``values`` (absolute values, so at least 0, as the loop's running maximum)."""
    if len(values) == 1:
        return values[0]
    if c:
        rest = _largest(values[1:], c)
        return f"({values[0]} >= {rest} ? {values[0]} : {rest})"
    return f"max({', '.join(values)})"


def _pivot(w: _Writer, k: int, n: int) -> None:
    """Choose the pivot of column k (the first largest) and interchange its row with row k."""
    if k == n - 1:
        return
    chosen, largest = f"bgc_p_{k}", f"bgc_m_{k}"
    w.declare(chosen, str(k), integer=True)
    w.declare(largest, f"{w.abs}({_a(k, k)})")
    for i in range(k + 1, n):
        w.block(f"{w.abs}({_a(i, k)}) > {largest}", [f"{chosen} = {i}", f"{largest} = {w.abs}({_a(i, k)})"])
    for i in range(k + 1, n):
        body = []
        for x, y in [(_a(k, j), _a(i, j)) for j in range(k, n)] + [(_b(k), _b(i)), (_s(k), _s(i))]:
            body += w.exchange(x, y)
        w.block(f"{chosen} == {i}", body)


class _Writer:
    """Statements of one language: C (declarations, braces) or Python."""

    def __init__(self, c: bool):
        self.c = c
        self.lines: list[str] = []
        self.abs = "fabs" if c else "abs"

    def declare(self, name: str, value: str, integer: bool = False) -> None:
        if self.c:
            self.lines.append(f"{'int' if integer else 'double'} {name} = {value};")
        else:
            self.lines.append(f"{name} = {value}")

    def assign(self, name: str, value: str) -> None:
        self.lines.append(f"{name} = {value}{';' if self.c else ''}")

    def block(self, condition: str, body: list[str]) -> None:
        """``if condition: body`` (each body line a statement without its terminator)."""
        if self.c:
            self.lines.append(f"if ({condition}) {{")
            self.lines += [f"    {line}" + ("" if line.endswith(("{", "}", ";")) else ";") for line in body]
            self.lines.append("}")
        else:
            self.lines.append(f"if {condition}:")
            self.lines += [f"    {line}" for line in body]

    def exchange(self, x: str, y: str) -> list[str]:
        if self.c:
            return ["{", f"    const double bgc_t = {x};", f"    {x} = {y};", f"    {y} = bgc_t;", "}"]
        return [f"{x}, {y} = {y}, {x}"]

    def factor(self, i: int, k: int, n: int) -> None:
        factor = f"bgc_f_{i}_{k}"
        self.declare(factor, f"{_a(i, k)} / {_a(k, k)}")
        for j in range(k + 1, n):
            self.assign(_a(i, j), f"{_a(i, j)} - {factor} * {_a(k, j)}")
        self.assign(_b(i), f"{_b(i)} - {factor} * {_b(k)}")
