"""CVODE on bgc's generated Python right-hand side, in the scikit-sundae venv (build/sundae-venv).

    python stiff_cvode.py MODULE.py PARAMETERS.json T_END RTOL ATOL POINTS LOWER UPPER REPEATS

Loads the generated Python module (numpy only) from its file, integrates it from its initial state
with CVODE's BDF (the banded direct linear solver with bgc's analytic ``jacobian``, bandwidths
LOWER and UPPER in the model's own order of the states) and prints one JSON line: the wall times of
REPEATS runs, the states at POINTS evenly spaced instants, the scikit-sundae version.
"""

from __future__ import annotations

import importlib.util
import json
import sys
import time

import numpy
import sksundae
from sksundae.cvode import CVODE


def main(argv: list[str]) -> int:
    path, parameters, t_end, rtol, atol, points, lower, upper, repeats = argv
    spec = importlib.util.spec_from_file_location("model", path)
    model = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(model)
    p = model.default_parameters()
    for name, value in json.loads(open(parameters, encoding="utf-8").read()).items():
        p[list(model.PARAMETER_NAMES).index(name)] = value
    modes, x0 = model.initial_modes(), model.x0(p)
    u = model.default_inputs(0.0, p)

    def rhs(t, y, yp):
        yp[:] = model.rhs(t, y, u, p, modes)

    def jacobian(t, y, yp, jj):
        jj[:, :] = model.jacobian(t, y, u, p, modes)

    grid = numpy.linspace(0.0, float(t_end), int(points))
    seconds, solution = [], None
    for _ in range(int(repeats)):
        solver = CVODE(rhs, method="BDF", rtol=float(rtol), atol=float(atol), linsolver="band", lband=int(lower),
                       uband=int(upper), jacfn=jacobian, max_num_steps=100000)
        start = time.perf_counter()
        solution = solver.solve(grid, x0)
        seconds.append(time.perf_counter() - start)
        if not solution.success:
            raise SystemExit(f"CVODE failed: {solution.message}")
    print(json.dumps({"seconds": seconds, "x": numpy.asarray(solution.y).tolist(), "version": sksundae.__version__}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
