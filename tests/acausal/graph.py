"""A linear bond graph as plain data, written as ``.bg`` text.

The graph holds what the reference (``reference.py``) and the text writer need and nothing of
bgc: elements with a kind and a parameter, bonds with a tail, a head and (at two-ports) the port
number, and the sources' waveforms.  Every parameter is a named ``param`` of the model.  The
``.bg`` text also declares an ``output`` for every port variable of every element and junction
(``c1_e = c1.e``, ``tf1_f2 = tf1.f2``, ``j3_e = j3.e``), so every bond's effort and flow can be
observed: each bond touches an element, or joins a 0- and a 1-junction.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace

__all__ = ["Bond", "Element", "Graph", "ONE_PORTS", "TWO_PORTS", "JUNCTIONS", "SOURCES", "STORAGES",
           "port_variables"]

ONE_PORTS = ("Se", "Sf", "C", "I", "R")
SOURCES = ("Se", "Sf")
STORAGES = ("C", "I")
TWO_PORTS = ("TF", "GY")
JUNCTIONS = ("0", "1")

#: the principal parameter's name prefix per kind (``C_c1``, ``m_tf2``); sources' are amplitudes
_PARAMETER_PREFIX = {"C": "C", "I": "I", "R": "R", "TF": "m", "GY": "r", "Se": "E", "Sf": "F"}
#: the name of the one frequency shared by every time-varying source of a graph
OMEGA = "omega"


@dataclass(frozen=True)
class Element:
    """One node of the graph: ``kind`` of ONE_PORTS, TWO_PORTS or JUNCTIONS.

    ``value`` is the principal parameter (None for junctions); ``waveform`` of a source is
    'const' (value), 'sin' (value*sin(omega*t)) or 'cos' (value*cos(omega*t)).  A time-varying
    source that is ``modulated`` is written as an MSe or MSf driven by a top-level ``input``
    whose default is the waveform, so bgc takes its rate from the input, not from the element."""

    kind: str
    name: str
    value: float | None = None
    waveform: str = "const"
    modulated: bool = False

    @property
    def parameter(self) -> str | None:
        return None if self.value is None else f"{_PARAMETER_PREFIX[self.kind]}_{self.name}"


@dataclass(frozen=True)
class Bond:
    """A bond, half arrow from ``tail`` to ``head``; ``*_port`` is '1' or '2' at a two-port, else ''."""

    tail: str
    head: str
    tail_port: str = ""
    head_port: str = ""

    def end(self, node: str, port: str = "") -> bool:
        """True when this bond has an end at ``node`` (at ``port`` of a two-port)."""
        return (self.tail == node and self.tail_port == port) or (self.head == node and self.head_port == port)

    def into(self, node: str) -> int:
        """+1 when the half arrow points into ``node``, -1 when it points away."""
        return 1 if self.head == node else -1

    def other(self, node: str) -> str:
        return self.head if self.tail == node else self.tail


@dataclass(frozen=True)
class Graph:
    """A linear bond graph: elements, bonds and the sources' common frequency ``omega``."""

    name: str
    elements: tuple[Element, ...]
    bonds: tuple[Bond, ...]
    omega: float = 1.0
    family: str = ""
    seed: int = 0
    notes: tuple[str, ...] = field(default_factory=tuple)

    def element(self, name: str) -> Element:
        return next(e for e in self.elements if e.name == name)

    def bonds_at(self, name: str) -> list[Bond]:
        return [b for b in self.bonds if name in (b.tail, b.head)]

    def port(self, name: str, port: str = "") -> Bond:
        """The bond at ``port`` of element ``name`` ('' for a one-port)."""
        return next(b for b in self.bonds if b.end(name, port))

    @property
    def time_varying(self) -> bool:
        return any(e.waveform != "const" for e in self.elements if e.kind in SOURCES)

    @property
    def storages(self) -> list[Element]:
        return [e for e in self.elements if e.kind in STORAGES]

    def parameters(self) -> dict[str, float]:
        """Every parameter of the model by name, in declaration order."""
        values = {e.parameter: e.value for e in self.elements if e.value is not None}
        if self.time_varying:
            values[OMEGA] = self.omega
        return values

    def without(self, names: set[str], bonds: set[int] = frozenset()) -> Graph:
        """A copy without the elements ``names`` and their bonds, and without bonds at ``bonds``."""
        kept = tuple(e for e in self.elements if e.name not in names)
        kept_bonds = tuple(b for i, b in enumerate(self.bonds)
                           if i not in bonds and b.tail not in names and b.head not in names)
        return replace(self, elements=kept, bonds=kept_bonds)

    def tidy(self) -> Graph:
        """The graph without elements that have no bond left."""
        used = {n for b in self.bonds for n in (b.tail, b.head)}
        return replace(self, elements=tuple(e for e in self.elements if e.name in used))

    @classmethod
    def from_bg(cls, text: str) -> Graph:
        """Reads back what ``to_bg`` writes (and nothing more: it is not bgc's parser)."""
        params: dict[str, float] = {}
        inputs: dict[str, str] = {}  # modulated source -> its input's waveform
        elements, bonds, name, family, seed = [], [], "", "", 0
        for line in text.splitlines():
            words = line.split("#")[0].split()
            if not words:
                continue
            if words[0] == "model":
                name = words[1]
                found = re.search(r"\((\w+), seed (\d+)\)", line)
                family, seed = (found.group(1), int(found.group(2))) if found else ("", 0)
            elif words[0] == "param":
                params[words[1]] = float(words[3])
            elif words[0] == "input":
                inputs[words[1].removeprefix("u_")] = words[3]
            elif words[0] == "bond":
                bonds.append(_read_bond(words[1], words[3]))
            elif words[0] in JUNCTIONS:
                elements.append(Element(words[0], words[1]))
            elif words[0] in ONE_PORTS + TWO_PORTS + ("MSe", "MSf"):
                elements.append(_read_element(words, params, inputs))
        return cls(name, tuple(elements), tuple(bonds), params.get(OMEGA, 1.0), family, seed)

    def to_bg(self) -> str:
        """The graph as ``.bg`` text: parameters, elements, bonds, and an output per port variable."""
        lines = [f"model {self.name} \"random linear bond graph ({self.family}, seed {self.seed})\""]
        lines += [f"  # {note}" for note in self.notes]
        lines += [f"  param {name} = {value!r}" for name, value in self.parameters().items()]
        lines += [f"  input u_{e.name} = {_waveform(e)}" for e in self.elements if e.modulated]
        lines += [f"  {_declaration(e)}" for e in self.elements]
        lines += [f"  bond {_endpoint(b.tail, b.tail_port)} -> {_endpoint(b.head, b.head_port)}" for b in self.bonds]
        outputs = [f"{e.name}_{v} = {e.name}.{v}" for e in self.elements for v in port_variables(e.kind)]
        lines += [f"  output {text}" for text in outputs]
        lines.append("end")
        return "\n".join(lines) + "\n"


def port_variables(kind: str) -> tuple[str, ...]:
    """The port variables bgc exposes for an element of ``kind`` (``c1.e``, ``c1.q``, ``tf1.f2``)."""
    return {"C": ("e", "f", "q"), "I": ("e", "f", "p"), "R": ("e", "f"), "Se": ("e", "f"), "Sf": ("e", "f"),
            "TF": ("e1", "f1", "e2", "f2"), "GY": ("e1", "f1", "e2", "f2"), "0": ("e",), "1": ("f",)}[kind]


def _declaration(e: Element) -> str:
    if e.kind in JUNCTIONS:
        return f"{e.kind} {e.name}"
    if e.modulated:
        return f"M{e.kind} {e.name}: {e.kind[1].lower()} = u_{e.name}"
    if e.kind in SOURCES and e.waveform != "const":
        return f"{e.kind} {e.name} = {_waveform(e)}"
    return f"{e.kind} {e.name} = {e.parameter}"


def _waveform(e: Element) -> str:
    return f"{e.parameter}*{e.waveform}({OMEGA}*t)"


def _read_element(words: list[str], params: dict[str, float], inputs: dict[str, str]) -> Element:
    modulated = words[0] in ("MSe", "MSf")
    kind, name = words[0].removeprefix("M"), words[1].rstrip(":")
    value = inputs[name] if modulated else words[3]
    found = re.fullmatch(r"(\w+)\*(sin|cos)\(omega\*t\)", value)
    parameter, waveform = (found.group(1), found.group(2)) if found else (value, "const")
    element = Element(kind, name, params[parameter], waveform, modulated)
    assert element.parameter == parameter, f"parameter {parameter} of {name} is not named {element.parameter}"
    return element


def _read_bond(tail: str, head: str) -> Bond:
    (t, _, tp), (h, _, hp) = tail.partition("."), head.partition(".")
    return Bond(t, h, tp, hp)


def _endpoint(node: str, port: str) -> str:
    return f"{node}.{port}" if port else node
