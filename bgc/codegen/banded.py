"""The band order of a model's states for the implicit native integrator (RODAS4).

RODAS4 factors the iteration matrix ``I / (h gamma) - J`` once per step.  A bond graph's Jacobian
is sparse and, in a chain or a ladder, nearly banded; ordering the states by reverse Cuthill-McKee
(George & Liu, Computer Solution of Large Sparse Positive Definite Systems, 1981; here
``scipy.sparse.csgraph.reverse_cuthill_mckee`` on the symmetrised pattern of ``JACOBIAN_SPARSITY``)
makes it banded with a small bandwidth, and a banded LU costs ``n * lower * (lower + upper)``
instead of ``n**3 / 3``.  The order is computed here, when the C is rendered (the driver, the FMU)
or when a C model is loaded (the runtime behind ``bgc.simulate``), and given to the C integrator as
a table; where the band is not much narrower than the matrix (or the pattern is unknown) the order
is the identity and the LU dense.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

__all__ = ["BandOrder", "band_order"]


@dataclass(frozen=True)
class BandOrder:
    """The states in band order (``order[i]`` is the model's index of row i) and the lower and
    upper bandwidths of the permuted iteration matrix (``n - 1`` both: dense)."""

    order: tuple[int, ...]
    lower: int
    upper: int

    @property
    def banded(self) -> bool:
        return len(self.order) > 1 and self.lower < len(self.order) - 1


def _dense(n: int) -> BandOrder:
    return BandOrder(tuple(range(n)), max(n - 1, 0), max(n - 1, 0))


def _bandwidths(order: Iterable[int], entries: Iterable[tuple[int, int]]) -> tuple[int, int]:
    position = {state: row for row, state in enumerate(order)}
    lower = upper = 0
    for i, j in entries:
        offset = position[j] - position[i]
        lower, upper = max(lower, -offset), max(upper, offset)
    return lower, upper


def band_order(n: int, entries: Iterable[tuple[int, int]] | None) -> BandOrder:
    """The band order of ``n`` states whose Jacobian may be nonzero at ``entries`` ((row, column)
    pairs; None: unknown, dense).  Banded only where the band LU is cheaper than the dense one by
    a clear margin (its row, ``2 lower + upper + 1`` wide, at most half of n); deterministic (the
    same entries give the same order)."""
    if entries is None or n < 8:
        return _dense(n)
    pairs = sorted({(int(i), int(j)) for i, j in entries})
    import numpy
    import scipy.sparse
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    rows = [i for i, _ in pairs] + [j for _, j in pairs] + list(range(n))
    columns = [j for _, j in pairs] + [i for i, _ in pairs] + list(range(n))
    pattern = scipy.sparse.csr_matrix((numpy.ones(len(rows)), (rows, columns)), shape=(n, n))
    candidates = [tuple(range(n)), tuple(int(k) for k in reverse_cuthill_mckee(pattern, symmetric_mode=True))]
    widths = {order: _bandwidths(order, pairs) for order in candidates}
    order = min(candidates, key=lambda o: (2 * widths[o][0] + widths[o][1], widths[o]))  # the narrower LU row
    lower, upper = widths[order]
    if 2 * lower + upper + 1 > n // 2:
        return _dense(n)
    return BandOrder(order, lower, upper)
