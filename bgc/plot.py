"""Plots of a simulation run (needs the optional 'plot' extra: matplotlib)."""

from __future__ import annotations

from collections.abc import Sequence

from .simulate import SimResult, SimulationError

__all__ = ["plot_run"]


def plot_run(result: SimResult, path: str, variables: Sequence[str] | None = None,
             units: dict[str, str] | None = None, size: tuple[int, int] = (960, 640), dpi: int = 100) -> None:
    """Each chosen variable against time in its own panel, written as a PNG of ``size`` pixels."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise SimulationError("plotting needs matplotlib: pip install 'bgc[plot]'") from None
    names = list(variables or result.output_names or result.state_names)
    figure, axes = plt.subplots(len(names), 1, sharex=True, squeeze=False,
                                figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    for axis, name in zip(axes[:, 0], names, strict=True):
        axis.plot(result.t, result[name], linewidth=1.0)
        unit = (units or {}).get(name)
        axis.set_ylabel(f"{name} [{unit}]" if unit else name)
        axis.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    figure.savefig(path, dpi=dpi)
    plt.close(figure)
