"""Diagnostics: source spans, compiler-style error messages, and the one error type of bgc.

Every stage reports problems in the user's model as ``Diagnostic`` objects carrying a ``Span``;
a stage collects them and raises a single ``BgcError`` at its end, so a user sees all the
independent errors of a file at once. ``render`` prints them the way gcc and rustc do::

    models/x.bg:14:17: error: bond to undefined node 'j3'
       14 |   bond supply -> j3
          |                  ^^
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from enum import Enum

__all__ = ["Span", "Severity", "Note", "Diagnostic", "BgcError", "Reporter", "render", "render_all"]


@dataclass(frozen=True, order=True)
class Span:
    """A 1-based, inclusive-start, exclusive-end region of a source file, as compilers print it."""

    path: str
    line: int
    column: int
    end_line: int
    end_column: int

    @staticmethod
    def point(path: str, line: int, column: int, width: int = 1) -> Span:
        return Span(path, line, column, line, column + max(width, 1))


class Severity(Enum):
    ERROR = "error"
    WARNING = "warning"


@dataclass(frozen=True)
class Note:
    """A secondary message, optionally pointing at another place in the sources."""

    message: str
    span: Span | None = None


@dataclass(frozen=True)
class Diagnostic:
    """One message about the user's model, with the place it refers to."""

    message: str
    span: Span | None
    notes: tuple[Note, ...] = ()
    severity: Severity = Severity.ERROR
    code: str = ""

    def sort_key(self) -> tuple:
        span = self.span or Span("", 0, 0, 0, 0)
        return (span.path, span.line, span.column, self.message)


class BgcError(Exception):
    """Raised by any stage when the user's model is wrong; carries every diagnostic found."""

    def __init__(self, diagnostics: Iterable[Diagnostic]):
        self.diagnostics: tuple[Diagnostic, ...] = tuple(sorted(diagnostics, key=Diagnostic.sort_key))
        first = self.diagnostics[0].message if self.diagnostics else "error"
        super().__init__(first)


@dataclass
class Reporter:
    """Collects diagnostics during a stage; ``check()`` raises them together at the stage's end."""

    diagnostics: list[Diagnostic] = field(default_factory=list)

    def error(self, message: str, span: Span | None, *notes: Note, code: str = "") -> None:
        self.diagnostics.append(Diagnostic(message, span, tuple(notes), Severity.ERROR, code))

    def extend(self, diagnostics: Iterable[Diagnostic]) -> None:
        self.diagnostics.extend(diagnostics)

    @property
    def failed(self) -> bool:
        return any(d.severity is Severity.ERROR for d in self.diagnostics)

    def check(self) -> None:
        if self.failed:
            raise BgcError(self.diagnostics)


def _excerpt(span: Span, sources: Mapping[str, str]) -> list[str]:
    """The source line of ``span`` and a caret line underneath the spanned columns."""
    text = sources.get(span.path)
    if text is None:
        return []
    lines = text.splitlines()
    if not 1 <= span.line <= len(lines):
        return []
    source_line = lines[span.line - 1].rstrip("\r\n").expandtabs(1)
    end = span.end_column if span.end_line == span.line else len(source_line) + 1
    width = max(1, min(end, len(source_line) + 1) - span.column)
    gutter = " " * (len(str(span.line)) + 1)
    return [
        f" {span.line} | {source_line}",
        f"{gutter} | {' ' * (span.column - 1)}{'^' * width}",
    ]


def _location(span: Span | None) -> str:
    return f"{span.path}:{span.line}:{span.column}: " if span else "bgc: "


def render(diagnostic: Diagnostic, sources: Mapping[str, str]) -> str:
    """Format one diagnostic: ``file:line:col: error: message``, excerpt, then notes."""
    head = f"{_location(diagnostic.span)}{diagnostic.severity.value}: {diagnostic.message}"
    out = [head]
    if diagnostic.span:
        out += _excerpt(diagnostic.span, sources)
    for note in diagnostic.notes:
        if note.span:
            out.append(f"{_location(note.span)}note: {note.message}")
            out += _excerpt(note.span, sources)
        else:
            out.append(f"note: {note.message}")
    return "\n".join(out)


def render_all(error: BgcError, sources: Mapping[str, str]) -> str:
    """Every diagnostic of ``error``, separated by newlines, ending with a count line."""
    body = [render(d, sources) for d in error.diagnostics]
    n = sum(d.severity is Severity.ERROR for d in error.diagnostics)
    body.append(f"{n} error{'s' if n != 1 else ''} generated.")
    return "\n".join(body) + "\n"
