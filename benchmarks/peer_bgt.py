"""Runs inside the peer's own virtual environment: BondGraphTools derives the chain's equations.

    python peer_bgt.py N REPEATS

builds the mass-spring-damper chain of ``benchmarks/families.py`` (same elements, same values)
with BondGraphTools, times ``constitutive_relations`` and prints one JSON line: the times and the
eigenvalues of the derived linear system dx/dt = A x + b, so the caller can check that both tools
derived the same dynamics before the time counts.  Imports only BondGraphTools, sympy and numpy.
"""

from __future__ import annotations

import json
import sys
import time
import warnings


def chain(n: int):
    """The chain: Se force -> 1 v1 {I mass1, R damp1} -> 0 s1 {C spring1} -> 1 v2 ... -> Sf wall."""
    import BondGraphTools as bgt

    model = bgt.new(name=f"chain_{n}")
    force, wall = bgt.new("Se", name="force", value=1.0), bgt.new("Sf", name="wall", value=0.0)
    bgt.add(model, force, wall)
    previous = force
    for i in range(1, n + 1):
        v, s = bgt.new("1", name=f"v{i}"), bgt.new("0", name=f"s{i}")
        mass = bgt.new("I", name=f"mass{i}", value=1.0)
        damp = bgt.new("R", name=f"damp{i}", value=0.5)
        spring = bgt.new("C", name=f"spring{i}", value=1 / 100)
        bgt.add(model, v, s, mass, damp, spring)
        for a, b in ((previous, v), (v, mass), (v, damp), (v, s), (s, spring)):
            bgt.connect(a, b)
        previous = s
    bgt.connect(previous, wall)
    return model


def eigenvalues(relations, n_states: int) -> list[list[float]]:
    """Eigenvalues of A from the implicit relations M dx + K x + c = 0 (sorted, as [re, im])."""
    import numpy
    import sympy

    dx = sympy.symbols(f"dx_0:{n_states}")
    x = sympy.symbols(f"x_0:{n_states}")
    m, _ = sympy.linear_eq_to_matrix(relations, dx)
    k = sympy.Matrix([[sympy.diff(r, xi) for xi in x] for r in relations])
    a = -numpy.linalg.solve(numpy.array(m.tolist(), dtype=float), numpy.array(k.tolist(), dtype=float))
    values = sorted(numpy.linalg.eigvals(a), key=lambda z: (round(z.real, 9), round(z.imag, 9)))
    return [[float(z.real), float(z.imag)] for z in values]


def main(argv: list[str]) -> int:
    n, repeats = int(argv[1]), int(argv[2])
    warnings.simplefilter("ignore")
    times = []
    for _ in range(repeats):
        model = chain(n)
        start = time.perf_counter()
        relations = model.constitutive_relations
        times.append(time.perf_counter() - start)
    from importlib import metadata

    print(json.dumps({"n": n, "seconds": times, "relations": len(relations),
                      "version": metadata.version("BondGraphTools"),
                      "eigenvalues": eigenvalues(relations, 2 * n)}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
