"""A short, human-readable summary of a flat model, as ``bgc check`` prints it."""

from __future__ import annotations

from collections import Counter

from . import ir
from .causality import Causality, CausalModel


def _format_value(value: float | None) -> str:
    return "?" if value is None else f"{value:.6g}"


def _multibonds(model: ir.Model) -> str:
    count = sum(b.dimension > 1 for b in model.bonds)
    return f" ({count} multibonds)" if count else ""


def summarise(model: ir.Model, causal: CausalModel | None = None) -> str:
    """Elements by kind, bonds, parameters, signals, declared states, modes, events, outputs; and, given
    the causal model, the causality of the storage elements."""
    counts = Counter(e.kind for e in model.elements)
    kinds = ", ".join(f"{counts[k]} {k.value}" for k in ir.ElementKind if counts[k])
    lines = [f"model {model.name}" + (f' "{model.description}"' if model.description else "") + f"  ({model.path})",
             f"  elements:   {len(model.elements)} ({kinds})",
             f"  bonds:      {len(model.bonds)}" + _multibonds(model),
             f"  parameters: {len(model.parameters)}"]
    for p in model.parameters:
        unit = f" [{p.unit}]" if p.unit else ""
        lines.append(f"    {p.name} = {_format_value(p.value)}{unit}" + (f"  {p.description}" if p.description else ""))
    sections = [("inputs", [i.name for i in model.inputs]), ("signals", [s.name for s in model.signals]),
                ("states declared", [s.name for s in model.states]), ("modes", [m.name for m in model.modes]),
                ("events", [f"{e.trigger.value}(...) line {e.span.line}" for e in model.events]),
                ("outputs", [o.name for o in model.outputs])]
    for title, names in sections:
        if names:
            lines.append(f"  {title + ':':<11} {len(names)} ({', '.join(names)})")
    if causal is not None:
        lines.append("  causality:  " + _causality(causal))
    return "\n".join(lines)


def _causality(causal: CausalModel) -> str:
    """'assigned: 2 storage elements in integral causality, 1 in derivative causality (C2)'."""
    derivative = sorted(name for name, c in causal.storage.items() if c is Causality.DERIVATIVE)
    integral = len(causal.storage) - len(derivative)
    text = f"assigned (no conflict): {integral} storage element{'s' if integral != 1 else ''} in integral causality"
    if derivative:
        text += f", {len(derivative)} in derivative causality ({', '.join(derivative)})"
    return text
