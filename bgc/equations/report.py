"""The sorted equations in readable form, as ``bgc equations`` prints them."""

from __future__ import annotations

import sympy

from .. import ode


def format_equations(system: ode.OdeSystem) -> str:
    """The sorted equations in readable form, as ``bgc equations`` prints them."""
    lines = [f"equations of model {system.name}", "states:"]
    lines += [f"  {s.name}  ({s.description}), initial {sympy.sstr(s.initial)}" for s in system.states]
    if system.constants:
        lines.append("constants:")
        lines += [f"  {c.target} = {sympy.sstr(c.rhs)}" for c in system.constants]
    lines.append("sorted equations:")
    for item in system.steps:
        targets = ", ".join(map(str, getattr(item, "targets", ())))
        if isinstance(item, ode.Assignment):
            lines.append(f"  {item.target} = {sympy.sstr(item.rhs)}    # {item.origin.text}")
        elif isinstance(item, ode.LinearBlock):
            lines.append(f"  solve A * [{targets}] = b by LU with partial pivoting    # {item.origin.text}")
        else:
            lines.append(f"  solve 0 = F({targets}) by Newton    # {item.origin.text}")
    lines.append("derivatives:")
    lines += [f"  {d.target} = {sympy.sstr(d.rhs)}" for d in system.derivatives]
    if system.outputs:
        lines.append("outputs:")
        lines += [f"  {o.target} = {sympy.sstr(o.rhs)}" for o in system.outputs]
    if system.decisions:
        lines.append("decisions:")
        lines += [f"  - {d}" for d in system.decisions]
    return "\n".join(lines)
