"""The clutch's engagement time over the contact force: a parameter study on Dask against the closed
form of the seed chapter (section 12.6, CASES.md):

    t1 = (omega10 - omega20) / ((M_R - M2)/J2 + (M_R - M1)/J1),   M_R = k F_c

    python examples/sweep_clutch.py [--count 15] [--workers N | --scheduler tcp://host:8786]

Below M_R = M1 J2 / (J1 + J2) the slip never shrinks, and some contact forces above it are too weak
to make the disks stick within the 10 s run: those print as 'never'.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

import bgc
from bgc.sweeps import grid

MODEL = Path(__file__).resolve().parents[1] / "models" / "clutch.bg"
T_END = 10.0


def closed_form(F_c: float, M1=200.0, M2=0.0, J1=1.0, J2=5.0, k=0.038, omega10=200.0, omega20=0.0) -> float:
    """t1 of the chapter's equations, or NaN if the disks do not stick within the run."""
    M_R = k * F_c
    rate = (M_R - M2) / J2 + (M_R - M1) / J1
    t1 = (omega10 - omega20) / rate if rate > 0 else math.inf
    return t1 if t1 <= T_END else math.nan


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=15, help="contact forces from 1000 to 8000 N (default 15)")
    parser.add_argument("--workers", type=int, help="LocalCluster workers (default: the cores)")
    parser.add_argument("--scheduler", help="an existing Dask scheduler instead")
    args = parser.parse_args(argv)
    study = bgc.sweep(MODEL, grid({"F_c": np.linspace(1000, 8000, args.count)}), ["t1=event(1)"], t_end=T_END,
                      rtol=1e-10, atol=1e-10, points=101, workers=args.workers, scheduler=args.scheduler)
    print(f"{'F_c [N]':>10} {'t1 study [s]':>14} {'t1 closed form [s]':>20}")
    for F_c, t1 in zip(study["F_c"].values, study["t1"].values, strict=True):
        expected = closed_form(float(F_c))
        print(f"{F_c:>10.1f} {_shown(t1):>14} {_shown(expected):>20}")
    return 0


def _shown(t: float) -> str:
    return "never" if math.isnan(t) else f"{t:.6f}"


if __name__ == "__main__":
    raise SystemExit(main())
