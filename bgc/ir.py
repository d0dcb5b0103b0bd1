"""The intermediate representation: plain frozen dataclasses, no behaviour beyond validation.

Two layers:

* the *parsed* layer (``SourceFile``, ``ModelDef`` and the statement records), what one ``.bg``
  file says, with element kinds still as written and submodels not yet instantiated;
* the *flat* layer (``Model``), one bond graph with hierarchical names (``tank1.C1``), every
  element kind resolved to an ``ElementKind``, every port of every bond known.

Expressions are sympy objects whose free symbols are *names*: a parameter ``R_f``, a signal
``u``, a state ``phi``, a mode ``b``, the time ``t``, or a port variable ``field.f`` (the flow
of element ``field``).  In the flat layer all names are fully qualified.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import sympy

from .diagnostics import Span

__all__ = [
    "ElementKind", "Stroke", "Trigger", "Ref", "Expr", "Parameter", "Input", "Relation",
    "ElementDecl", "Endpoint", "BondDecl", "Signal", "StateDecl", "Init", "Mode", "Action",
    "Event", "Output", "PortDecl", "ModelDef", "Import", "SourceFile", "Element", "Bond",
    "Model", "TIME", "PORT_VARIABLES",
]

TIME = sympy.Symbol("t")


class ElementKind(Enum):
    """The bond-graph elements bgc knows, by their usual symbols."""

    SE = "Se"
    SF = "Sf"
    MSE = "MSe"
    MSF = "MSf"
    C = "C"
    I = "I"  # noqa: E741 -- the inertia element's standard name
    R = "R"
    TF = "TF"
    GY = "GY"
    MTF = "MTF"
    MGY = "MGY"
    ZERO = "0"
    ONE = "1"
    DE = "De"
    DF = "Df"
    SS = "SS"

    @property
    def is_junction(self) -> bool:
        return self in (ElementKind.ZERO, ElementKind.ONE)

    @property
    def is_two_port(self) -> bool:
        return self in (ElementKind.TF, ElementKind.GY, ElementKind.MTF, ElementKind.MGY)

    @property
    def is_storage(self) -> bool:
        return self in (ElementKind.C, ElementKind.I)

    @property
    def is_field_capable(self) -> bool:
        """Kinds that may be declared as multiport fields, ``C(2) crystal``."""
        return self in (ElementKind.C, ElementKind.I, ElementKind.R)


#: Port variables of a one-port of each kind, as referenced in expressions (``C1.q``).
PORT_VARIABLES: dict[ElementKind, tuple[str, ...]] = {
    ElementKind.SE: ("e", "f"), ElementKind.SF: ("e", "f"),
    ElementKind.MSE: ("e", "f"), ElementKind.MSF: ("e", "f"),
    ElementKind.C: ("e", "f", "q"), ElementKind.I: ("e", "f", "p"),
    ElementKind.R: ("e", "f"), ElementKind.DE: ("e",), ElementKind.DF: ("f",),
    ElementKind.SS: ("e", "f"), ElementKind.ZERO: ("e",), ElementKind.ONE: ("f",),
}


class Stroke(Enum):
    """Which end of a bond carries the causal stroke; the element there receives the effort."""

    HEAD = "head"
    TAIL = "tail"


class Trigger(Enum):
    """How a ``when`` clause fires: a zero crossing with a direction, or a point in time."""

    RISING = "rising"
    FALLING = "falling"
    CROSSING = "crossing"
    AT = "at"


@dataclass(frozen=True)
class Ref:
    """One occurrence of a name in an expression, kept for error messages."""

    name: str
    span: Span


@dataclass(frozen=True)
class Expr:
    """A sympy expression (or immutable matrix) together with the names it mentions."""

    value: sympy.Basic
    refs: tuple[Ref, ...]
    span: Span


# ---- parsed layer ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Parameter:
    name: str
    expr: Expr
    unit: str | None
    description: str
    span: Span
    value: float | None = None  # filled in by elaboration


@dataclass(frozen=True)
class Input:
    """A signal input of a submodel, set by the instantiating model (``pid ctrl: u = ...``)."""

    name: str
    default: Expr | None
    unit: str | None
    description: str
    span: Span


@dataclass(frozen=True)
class Relation:
    """``variable = expr`` in an element declaration: a constitutive relation or a modulus."""

    variable: str
    expr: Expr
    span: Span


@dataclass(frozen=True)
class ElementDecl:
    kind: str
    kind_span: Span
    name: str
    dimension: int
    ports: int
    principal: Expr | None
    relations: tuple[Relation, ...]
    span: Span
    name_span: Span


@dataclass(frozen=True)
class Endpoint:
    node: str
    port: str | None
    span: Span


@dataclass(frozen=True)
class BondDecl:
    name: str | None
    tail: Endpoint
    head: Endpoint
    fixed_stroke: Stroke | None
    dimension: int
    span: Span


@dataclass(frozen=True)
class Signal:
    name: str
    expr: Expr
    unit: str | None
    description: str
    span: Span


@dataclass(frozen=True)
class StateDecl:
    """An extra state declared by its derivative, ``der(phi) = joint.f``."""

    name: str
    derivative: Expr
    unit: str | None
    description: str
    span: Span


@dataclass(frozen=True)
class Init:
    """An initial value of a state, ``init phi = pi/2`` or ``init Jm.p = 0``."""

    target: Ref
    expr: Expr
    span: Span


@dataclass(frozen=True)
class Mode:
    """A discrete variable, constant between events (``mode b = 1``)."""

    name: str
    initial: Expr
    description: str
    span: Span


@dataclass(frozen=True)
class Action:
    """An event action: set a mode (``b = 1``) or re-initialise a state (``reinit J2.p = ...``)."""

    target: Ref
    expr: Expr
    reinit: bool
    span: Span


@dataclass(frozen=True)
class Event:
    trigger: Trigger
    expr: Expr
    guard: Expr | None
    actions: tuple[Action, ...]
    span: Span


@dataclass(frozen=True)
class Output:
    name: str
    expr: Expr
    unit: str | None
    description: str
    span: Span


@dataclass(frozen=True)
class PortDecl:
    """A named port of a submodel, bound to one of its nodes (``port inlet = j0``)."""

    name: str
    target: Endpoint
    span: Span


@dataclass(frozen=True)
class ModelDef:
    name: str
    description: str
    parameters: tuple[Parameter, ...]
    inputs: tuple[Input, ...]
    elements: tuple[ElementDecl, ...]
    bonds: tuple[BondDecl, ...]
    signals: tuple[Signal, ...]
    states: tuple[StateDecl, ...]
    inits: tuple[Init, ...]
    modes: tuple[Mode, ...]
    events: tuple[Event, ...]
    outputs: tuple[Output, ...]
    ports: tuple[PortDecl, ...]
    span: Span
    name_span: Span


@dataclass(frozen=True)
class Import:
    path: str
    span: Span


@dataclass(frozen=True)
class SourceFile:
    path: str
    imports: tuple[Import, ...]
    models: tuple[ModelDef, ...]


# ---- flat layer -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Element:
    """A bond-graph element of the flat model; ``relations`` include the principal value."""

    name: str
    kind: ElementKind
    dimension: int
    ports: int
    relations: tuple[Relation, ...]
    span: Span

    def relation(self, variable: str) -> Relation | None:
        return next((r for r in self.relations if r.variable == variable), None)


@dataclass(frozen=True)
class Bond:
    """A power bond from ``tail`` to ``head`` (the half arrow points at the head).

    Ports are ``"1"``, ``"2"``, ... for two-ports and fields, ``""`` for one-ports and junctions.
    """

    name: str
    tail: str
    tail_port: str
    head: str
    head_port: str
    fixed_stroke: Stroke | None
    dimension: int
    span: Span


@dataclass(frozen=True)
class Model:
    """One flat bond graph with its parameters, signals, states, modes, events and outputs."""

    name: str
    description: str
    path: str
    parameters: tuple[Parameter, ...]
    inputs: tuple[Input, ...]  # inputs of the top model: signals a user or an analysis drives
    elements: tuple[Element, ...]
    bonds: tuple[Bond, ...]
    signals: tuple[Signal, ...]
    states: tuple[StateDecl, ...]
    inits: tuple[Init, ...]
    modes: tuple[Mode, ...]
    events: tuple[Event, ...]
    outputs: tuple[Output, ...]
    sources: tuple[tuple[str, str], ...]  # (path, text) of every file read, for diagnostics

    def element(self, name: str) -> Element:
        return next(e for e in self.elements if e.name == name)

    def bonds_of(self, name: str) -> tuple[Bond, ...]:
        return tuple(b for b in self.bonds if name in (b.tail, b.head))

    def _repr_svg_(self) -> str | None:
        """The causal bond graph as SVG, for notebooks (None when Graphviz is not installed)."""
        from .draw import svg

        return svg(self)
