"""Diagnostics: source spans, compiler-style error messages, and the one error type of bgc.

Every stage reports problems in the user's model as ``Diagnostic`` objects carrying a ``Span``;
a stage collects them and raises a single ``BgcError`` at its end, so a user sees all the
independent errors of a file at once. ``render`` prints them the way gcc and rustc do::

    models/x.bg:14:17: error: bond to undefined node 'j3'
       14 |   bond supply -> j3
          |                  ^^
"""

from __future__ import annotations

import functools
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


def _excerpt(span: Span, sources: Mapping[str, str], width: int) -> list[str]:
    """The source line of ``span`` and a caret line underneath the spanned columns.

    ``width`` is the width of the line-number gutter, the same for every excerpt of a diagnostic.
    """
    lines = _source_lines(span, sources)
    if lines is None:
        return []
    source_line = "".join(ch if ch.isprintable() else "\ufffd" for ch in lines[span.line - 1].rstrip("\r\n")
                          .expandtabs(1))  # a control character would garble the terminal (NUL, ESC)
    column = min(max(span.column, 1), len(source_line) + 1)
    end = span.end_column if span.end_line == span.line else len(source_line) + 1
    carets = max(1, min(end, len(source_line) + 1) - column)
    source_line, column, carets = _window(source_line, column, carets)
    return [
        f" {span.line:>{width}} | {source_line}",
        f" {'':>{width}} | {' ' * (column - 1)}{'^' * carets}",
    ]


#: An excerpt shows at most this many characters of a source line, around the caret.
EXCERPT_WIDTH = 160


def _window(line: str, column: int, carets: int) -> tuple[str, int, int]:
    """A line longer than EXCERPT_WIDTH cut to the part around ``column`` ('...' where it is cut)."""
    if len(line) <= EXCERPT_WIDTH:
        return line, column, carets
    start = max(0, min(column - 1 - EXCERPT_WIDTH // 4, len(line) - EXCERPT_WIDTH))
    text = line[start:start + EXCERPT_WIDTH]
    prefix = "..." if start > 0 else ""
    suffix = "..." if start + EXCERPT_WIDTH < len(line) else ""
    column = column - start + len(prefix)
    carets = max(1, min(carets, EXCERPT_WIDTH - (column - len(prefix) - 1)))
    return prefix + text + suffix, column, carets


def _source_lines(span: Span, sources: Mapping[str, str]) -> list[str] | None:
    """The lines of the file ``span`` points into, if that file and line are known."""
    text = sources.get(span.path)
    if text is None:
        return None
    lines = _lines(text)
    return lines if 1 <= span.line <= len(lines) else None


@functools.lru_cache(maxsize=8)
def _lines(text: str) -> list[str]:
    """The lines of a source text, split once for all the diagnostics of a file (a file of 100,000
    mistakes is rendered in time linear in its length).  Callers only read the list."""
    return text.split("\n")  # as the parser counts lines (splitlines would also split at \f)


def _location(span: Span | None) -> str:
    return f"{span.path}:{span.line}:{span.column}: " if span else "bgc: "


def render(diagnostic: Diagnostic, sources: Mapping[str, str]) -> str:
    """Format one diagnostic: ``file:line:col: error: message``, excerpt, then notes."""
    spans = [s for s in [diagnostic.span, *(n.span for n in diagnostic.notes)]
             if s is not None and _source_lines(s, sources) is not None]
    width = max((len(str(s.line)) for s in spans), default=1)
    out = [f"{_location(diagnostic.span)}{diagnostic.severity.value}: {diagnostic.message}"]
    if diagnostic.span:
        out += _excerpt(diagnostic.span, sources, width)
    for note in diagnostic.notes:
        if note.span:
            out.append(f"{_location(note.span)}note: {note.message}")
            out += _excerpt(note.span, sources, width)
        else:
            out.append(f"note: {note.message}")
    return "\n".join(out)


def render_all(error: BgcError, sources: Mapping[str, str]) -> str:
    """Every diagnostic of ``error``, separated by newlines, ending with a count line."""
    body = [render(d, sources) for d in error.diagnostics]
    n = sum(d.severity is Severity.ERROR for d in error.diagnostics)
    body.append(f"{n} error{'s' if n != 1 else ''} generated.")
    return "\n".join(body) + "\n"
