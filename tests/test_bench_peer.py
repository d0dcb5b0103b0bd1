"""The peer benchmark's correctness check: bgc's side of the eigenvalue comparison is right.

The timing itself is `make bench`'s business; here only the numbers that gate a time are checked.
"""

from __future__ import annotations

import math

import pytest

from benchmarks.peer import bgc_eigenvalues, bgc_stages, same_spectrum


def test_one_cell_chain_has_the_eigenvalues_of_a_damped_oscillator(tmp_path):
    # m v' = F - d v - k q, q' = v with m = 1, d = 0.5, k = 100: s^2 + 0.5 s + 100 = 0.
    _, _, causal = bgc_stages(1, tmp_path)
    values = bgc_eigenvalues(causal)
    omega = math.sqrt(100 - 0.25**2)
    assert values == [pytest.approx([-0.25, -omega], abs=1e-12), pytest.approx([-0.25, omega], abs=1e-12)]


def test_spectra_are_compared_relative_to_the_largest_eigenvalue():
    a = [[-0.25, -100.0], [-0.25, 100.0]]
    assert same_spectrum(a, [[-0.25, -100.0 + 1e-7], [-0.25, 100.0]])  # 1e-9 relative
    assert not same_spectrum(a, [[-0.25, -100.0 + 1e-5], [-0.25, 100.0]])  # 1e-7 relative
    assert not same_spectrum(a, a[:1])
