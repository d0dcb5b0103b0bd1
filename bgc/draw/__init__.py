"""Drawings of bond graphs: the model, its causal strokes and what the causality report explains.

``bond_graph_dot(model)`` assigns causality (SCAP) and returns the causal bond graph as Graphviz
DOT text: element symbols, half arrows in the power direction, bond numbers, causal strokes at the
end that receives the effort, multibonds as double lines, submodels as labelled clusters, signal
connections dashed, and in colour, with a legend, the storage elements in derivative causality,
the bonds of each algebraic loop and, when SCAP fails, the elements and bonds of the causal
conflict (the graph is then drawn without strokes).  ``render`` lays the text out with Graphviz's
``dot`` program through the Python ``graphviz`` package (the optional extra ``bgc[draw]``); the
DOT text itself needs neither.
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import ir
from ..causality import CausalModel, assign_causality
from ..diagnostics import BgcError, Diagnostic
from .dot import to_dot
from .loops import Loop, algebraic_loops
from .scene import Scene, build_scene

__all__ = ["Drawing", "draw", "bond_graph_dot", "render", "svg", "FORMATS", "Loop", "algebraic_loops",
           "Scene", "build_scene", "to_dot"]

#: Output formats by file suffix; 'dot' is the layout's input text, the others are rendered by dot.
FORMATS = ("svg", "png", "pdf", "dot")
#: Resolution of PNG drawings: sharp in a report, small enough for a README.
PNG_DPI = 144


@dataclass(frozen=True)
class Drawing:
    """A bond graph ready to render: its scene and, if causality failed, the causal conflict."""

    scene: Scene
    conflict: BgcError | None = None

    def dot(self, dpi: int | None = None) -> str:
        return to_dot(self.scene, dpi)


def draw(model: ir.Model, *, causal: bool = True, flat: bool = False) -> Drawing:
    """The drawing of ``model``: after causality assignment unless ``causal`` is False.

    A causal conflict does not stop the drawing: the graph is drawn without strokes and the
    conflict's elements and bonds are marked; the error is returned with it."""
    if not causal:
        return Drawing(build_scene(model, flat=flat))
    try:
        causal_model: CausalModel = assign_causality(model)
    except BgcError as conflict:
        return Drawing(build_scene(model, conflict=conflict, flat=flat), conflict)
    return Drawing(build_scene(model, causal_model, flat=flat))


def bond_graph_dot(model: ir.Model, *, causal: bool = True, flat: bool = False) -> str:
    """The DOT text of ``model``'s (causal) bond graph."""
    return draw(model, causal=causal, flat=flat).dot()


def render(drawing: Drawing, format: str) -> bytes:
    """``drawing`` as ``format`` ('svg', 'png', 'pdf' or 'dot'); raster and vector formats need Graphviz."""
    if format == "dot":
        return drawing.dot().encode("utf-8")
    if format not in FORMATS:
        raise BgcError([Diagnostic(f"cannot draw to '{format}': the formats are " + ", ".join(FORMATS), None)])
    try:
        import graphviz
    except ImportError:
        raise BgcError([Diagnostic(f"drawing to .{format} needs the Python package graphviz: "
                                   "pip install 'bgc[draw]' (or draw to .dot, which needs nothing)", None)]) from None
    source = graphviz.Source(drawing.dot(PNG_DPI if format == "png" else None), engine="dot")
    try:
        return source.pipe(format=format)
    except graphviz.ExecutableNotFound:
        raise BgcError([Diagnostic(f"drawing to .{format} needs Graphviz's dot program, not found on PATH: "
                                   "install Graphviz (apt-get install graphviz, brew install graphviz) "
                                   "or draw to .dot", None)]) from None


def svg(model: ir.Model) -> str | None:
    """The causal bond graph of ``model`` as SVG text; None when Graphviz is not installed."""
    try:
        return render(draw(model), "svg").decode("utf-8")
    except BgcError:
        return None
