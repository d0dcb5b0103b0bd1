"""One BLAS thread while the reference and the checks run.

The matrices here are small (tens to a few hundred rows), for which OpenBLAS's worker threads
only cost: on a loaded machine they spin for the cores the test workers need, and an SVD of
150 x 150 then takes a hundred times longer.  numpy and scipy each carry an OpenBLAS; this sets
both to one thread through their exported ``*_set_num_threads`` and restores the count after.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import os

import numpy
import scipy

__all__ = ["single_threaded"]


def _libraries() -> list[tuple[ctypes.CDLL, str]]:
    found = []
    for package in (numpy, scipy):
        folder = os.path.join(os.path.dirname(os.path.dirname(package.__file__)), f"{package.__name__}.libs")
        for path in sorted(glob.glob(os.path.join(folder, "*openblas*.so*"))):
            library = ctypes.CDLL(path)
            for suffix in ("64_", ""):
                if hasattr(library, f"scipy_openblas_set_num_threads{suffix}"):
                    found.append((library, suffix))
                    break
    return found


_LIBRARIES = _libraries()


@contextlib.contextmanager
def single_threaded():
    """Run the body with one OpenBLAS thread in numpy's and scipy's BLAS (no-op without them)."""
    previous = [getattr(lib, f"scipy_openblas_get_num_threads{s}")() for lib, s in _LIBRARIES]
    for lib, suffix in _LIBRARIES:
        getattr(lib, f"scipy_openblas_set_num_threads{suffix}")(1)
    try:
        yield
    finally:
        for (lib, suffix), count in zip(_LIBRARIES, previous, strict=True):
            getattr(lib, f"scipy_openblas_set_num_threads{suffix}")(count)
