"""Human-readable reports of a simulation run, as ``bgc simulate`` and ``make demo`` print them."""

from __future__ import annotations

from collections.abc import Sequence

from .simulate import SimResult


def print_run(result: SimResult, variables: Sequence[str] | None = None) -> None:
    names = list(variables or (result.state_names + result.output_names + result.mode_names))
    width = max(len(n) for n in names) if names else 4
    t_end = float(result.t[-1])
    print(f"final values at t = {t_end:g} s:")
    for name in names:
        print(f"  {name:<{width}}  {result[name][-1]: .10g}")
    fired = [e for e in result.events if e.fired]
    if result.events:
        print(f"events: {len(result.events)} ({len(fired)} changed the model)")
        for e in result.events[:20]:
            modes = ", ".join(f"{n}={v:g}" for n, v in zip(result.mode_names, e.modes, strict=True))
            print(f"  t = {e.t:.9g} s  {e.name}{'' if e.fired else '  (guard false)'}  {modes}")
        if len(result.events) > 20:
            print(f"  ... {len(result.events) - 20} more")
