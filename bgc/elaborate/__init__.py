"""Parsed files to one flat model: imports resolved, names checked, submodels instantiated.

``load(path)`` reads a ``.bg`` file and the files it imports, checks every model definition
(names, element kinds, relations, references), instantiates the chosen model with hierarchical
names (``faulty.C1``), assigns the ports of every bond and checks the bond structure of the flat
bond graph (one bond per one-port, two per two-port, each port once, matching dimensions), and
evaluates the parameters in dependency order.  All problems are collected and raised together.
"""

from __future__ import annotations

import errno
import os
import stat
from collections.abc import Iterable
from dataclasses import dataclass, field

from .. import dsl, ir
from ..collection import fewer_collections
from ..diagnostics import BgcError, Diagnostic, Note, Reporter, Span
from ..library import library_contents, resolve_import
from ..limits import MAX_FILE_BYTES
from .checks import _DefinitionChecker
from .flatten import _Flattener
from .structure import _check_structure, _finish
from .vocabulary import RELATIONS, describe, own_variables, principal_variable

__all__ = ["load", "load_text", "elaborate", "RELATIONS", "principal_variable", "describe", "own_variables",
           "BgcSourceError"]

# ---- public entry points --------------------------------------------------------------------


@fewer_collections
def load(path: str, model: str | None = None) -> ir.Model:
    """Read ``path`` (and its imports) and return the flat model ``model`` (default: the last)."""
    reporter = Reporter()
    text = _read(path, None, reporter)
    reporter.check()
    return load_text(text, path, model)


@fewer_collections
def load_text(text: str, path: str, model: str | None = None) -> ir.Model:
    """Like ``load`` for a text already in memory; imports are read relative to ``path``."""
    files = _Files()
    files.add(path, text)
    reporter = Reporter()
    root = dsl.parse_into(text, path, reporter)
    if root is None or not _read_imports(root, files, reporter):
        raise _with_sources(BgcError(reporter.diagnostics), files)  # syntax errors or missing files
    files.parsed[path] = root
    try:
        flat = elaborate(root, files.models(reporter), files.sources(), model)
    except BgcError as error:
        raise _with_sources(BgcError([*reporter.diagnostics, *error.diagnostics]), files) from None
    if reporter.failed:
        raise _with_sources(BgcError(reporter.diagnostics), files)
    return flat


class BgcSourceError(BgcError):
    """A ``BgcError`` that also carries the texts of the files it refers to, for rendering."""

    def __init__(self, diagnostics: Iterable[Diagnostic], sources: dict[str, str]):
        super().__init__(diagnostics)
        self.sources = sources


def _with_sources(error: BgcError, files: _Files) -> BgcSourceError:
    return BgcSourceError(error.diagnostics, dict(files.texts))


# ---- files and imports ----------------------------------------------------------------------


@dataclass
class _Files:
    texts: dict[str, str] = field(default_factory=dict)
    parsed: dict[str, ir.SourceFile] = field(default_factory=dict)

    def add(self, path: str, text: str) -> None:
        self.texts[path] = text

    def known(self, path: str) -> bool:
        """Whether ``path`` names a file already read (``./a.bg`` and ``a.bg`` are the same file)."""
        return any(os.path.normpath(p) == os.path.normpath(path) for p in self.texts)

    def sources(self) -> tuple[tuple[str, str], ...]:
        return tuple(sorted(self.texts.items()))

    def models(self, reporter: Reporter) -> dict[str, ir.ModelDef]:
        table: dict[str, ir.ModelDef] = {}
        for source in self.parsed.values():
            for definition in source.models:
                first = table.get(definition.name)
                if first is not None:
                    reporter.error(f"duplicate model name '{definition.name}'", definition.name_span,
                                   Note("first defined here", first.name_span))
                    continue
                table[definition.name] = definition
        return table


def _read(path: str, span: Span | None, reporter: Reporter, *notes: Note) -> str:
    """The text of ``path``; a missing or unreadable file is reported at ``span`` (the import).

    Only a regular file of at most MAX_FILE_BYTES is read: a FIFO, a device (``/dev/zero``,
    ``/dev/stdin`` on a terminal or a pipe) or a directory is refused without waiting on it."""
    try:
        data = _read_regular_file(path)
    except FileNotFoundError:
        reporter.error(f"cannot find file '{path}'", span, *notes)
        return ""
    except _NotReadable as refused:
        reporter.error(f"cannot read file '{path}': {refused}", span)
        return ""
    except OSError as error:
        reason = (error.strerror or "unreadable").lower()
        reporter.error(f"cannot read file '{path}': {reason}", span)
        return ""
    try:
        return data.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")  # as text mode reads it
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        column = error.start - (data.rfind(b"\n", 0, error.start) + 1) + 1
        imported = (Note("imported here", span),) if span is not None else ()
        reporter.error(f"the file is not UTF-8 text: byte 0x{data[error.start]:02x} cannot be read",
                       Span.point(path, line, column), *imported)
        return ""


class _NotReadable(Exception):
    """A file bgc does not read: not a regular file, or too large."""


def _read_regular_file(path: str) -> bytes:
    """The bytes of a regular file of at most MAX_FILE_BYTES.

    The file is opened without blocking (a FIFO would wait for a writer) and checked on the open
    descriptor, so it cannot be swapped for another kind of file between the check and the read."""
    descriptor = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    with os.fdopen(descriptor, "rb") as handle:
        status = os.fstat(handle.fileno())
        if stat.S_ISDIR(status.st_mode):
            raise IsADirectoryError(errno.EISDIR, "Is a directory", path)
        if not stat.S_ISREG(status.st_mode):
            raise _NotReadable(f"not a regular file (a {_file_kind(status.st_mode)})")
        if status.st_size > MAX_FILE_BYTES:
            raise _NotReadable(f"{status.st_size:,} bytes, more than bgc reads ({MAX_FILE_BYTES:,})")
        data = handle.read(MAX_FILE_BYTES + 1)
    if len(data) > MAX_FILE_BYTES:  # it grew while being read
        raise _NotReadable(f"more than bgc reads ({MAX_FILE_BYTES:,} bytes)")
    return data


def _file_kind(mode: int) -> str:
    kinds = ((stat.S_ISFIFO, "pipe"), (stat.S_ISCHR, "character device"), (stat.S_ISBLK, "block device"),
             (stat.S_ISSOCK, "socket"))
    return next((word for test, word in kinds if test(mode)), "special file")


def _read_imports(source: ir.SourceFile, files: _Files, reporter: Reporter) -> bool:
    """Read and parse every file ``source`` imports, recursively; False if one is missing or broken."""
    complete = True
    for imported in source.imports:
        path = resolve_import(source.path, imported.path)
        if files.known(path):
            continue
        before = len(reporter.diagnostics)
        text = _read(path, imported.span, reporter,
                     Note("an import is read relative to the folder of the file that imports it, then from "
                          f"each folder of $BGC_PATH and from {library_contents()}"))
        if len(reporter.diagnostics) > before:
            complete = False
            continue
        files.add(path, text)
        parsed = dsl.parse_into(text, path, reporter)
        if parsed is None:
            complete = False
            continue
        files.parsed[path] = parsed
        complete = _read_imports(parsed, files, reporter) and complete
    return complete


# ---- elaboration ----------------------------------------------------------------------------


def elaborate(root: ir.SourceFile, definitions: dict[str, ir.ModelDef],
              sources: tuple[tuple[str, str], ...], model: str | None = None) -> ir.Model:
    """Check the definitions reachable from the chosen model, then flatten it."""
    reporter = Reporter()
    chosen = _choose_model(root, definitions, model, reporter)
    reporter.check()
    reachable = _reachable(chosen, definitions, reporter)
    reporter.check()
    for definition in reachable:
        _DefinitionChecker(definition, definitions, reporter).run()
    flat = _Flattener(definitions)
    flat.instantiate(chosen, "", {}, chosen.span)
    if reporter.failed:
        # Name errors found: still report the bond-structure errors that cannot follow from them.
        _check_structure(flat, reporter, complete=False)
        reporter.check()
    return _finish(chosen, root.path, flat, sources)


def _choose_model(root: ir.SourceFile, definitions: dict[str, ir.ModelDef], name: str | None,
                  reporter: Reporter) -> ir.ModelDef:
    if name is not None:
        if name not in definitions:
            reporter.error(f"no model named '{name}'", None,
                           Note("models: " + ", ".join(sorted(definitions)) if definitions else "no models"))
            return None  # type: ignore[return-value]
        return definitions[name]
    if not root.models:
        reporter.error("file defines no model", Span.point(root.path, 1, 1),
                       Note("a model is written 'model name ... end'"))
        return None  # type: ignore[return-value]
    return root.models[-1]


def _instances(definition: ir.ModelDef, definitions: dict[str, ir.ModelDef]) -> list[ir.ElementDecl]:
    return [e for e in definition.elements if e.kind in definitions]


def _reachable(chosen: ir.ModelDef, definitions: dict[str, ir.ModelDef], reporter: Reporter) -> list[ir.ModelDef]:
    """Definitions used by ``chosen`` (itself first); a submodel that contains itself is an error."""
    order: list[ir.ModelDef] = []
    done: set[str] = set()

    def visit(definition: ir.ModelDef, stack: list[str], via: list[ir.ElementDecl]) -> None:
        if definition.name in done:
            return
        stack.append(definition.name)
        for instance in _instances(definition, definitions):
            if instance.kind in stack:
                _report_recursion(stack[stack.index(instance.kind):], via[stack.index(instance.kind):],
                                  instance, reporter)
                continue
            visit(definitions[instance.kind], stack, via + [instance])
        stack.pop()
        done.add(definition.name)
        order.append(definition)

    visit(chosen, [], [])
    return order[::-1]


def _report_recursion(models: list[str], via: list[ir.ElementDecl], instance: ir.ElementDecl,
                      reporter: Reporter) -> None:
    """``models[0]`` contains ``models[1]`` (through ``via[0]``) ... and the last contains the first."""
    current = models[-1]
    cycle = [current, *models[:-1], current] if len(models) > 1 else [current, current]
    notes = [Note(f"model '{outer}' contains an instance of '{inner}' here", step.kind_span)
             for outer, inner, step in zip(models, models[1:], via, strict=False)]
    reporter.error(f"recursive submodel: model '{current}' contains itself ({' -> '.join(cycle)})",
                   instance.kind_span, *notes)


