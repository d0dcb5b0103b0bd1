"""The model library bgc ships (``models/lib``: control.bg, hydraulics.bg, thermal.bg) and the
search path of ``import``.

An ``import "control.bg"`` is read relative to the folder of the file that imports it; if no such
file is there, from each folder of ``$BGC_PATH`` (separated by ``os.pathsep``, like Modelica's
MODELICAPATH), then from the shipped library: ``models/lib`` of the source tree, which a wheel
carries as ``bgc/library``.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["library_directory", "library_contents", "search_path", "resolve_import"]


def library_directory() -> Path | None:
    """The folder of the shipped library: ``bgc/library`` of a wheel, else ``models/lib`` of the source tree."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "library", here.parent / "models" / "lib"):
        if candidate.is_dir():
            return candidate
    return None


def library_contents() -> str:
    """``bgc's model library (control.bg, hydraulics.bg, thermal.bg)``, for messages."""
    library = library_directory()
    names = sorted(p.name for p in library.glob("*.bg")) if library is not None else []
    return f"bgc's model library ({', '.join(names)})" if names else "bgc's model library (not installed)"


def search_path() -> list[str]:
    """The folders an import is looked for in after the importing file's own: $BGC_PATH, then the library."""
    folders = [f for f in os.environ.get("BGC_PATH", "").split(os.pathsep) if f]
    library = library_directory()
    return folders + ([str(library)] if library is not None else [])


def resolve_import(importer: str, imported: str) -> str:
    """The path of the file ``imported`` (as written) by the file ``importer``: relative to the
    importer's folder if it is there or the name is absolute, else the first of the search path
    that has it, else the relative path (which the caller reports as missing)."""
    relative = os.path.normpath(os.path.join(os.path.dirname(importer), imported))
    if os.path.isabs(imported) or os.path.exists(relative):
        return relative
    for folder in search_path():
        candidate = os.path.join(folder, imported)
        if os.path.isfile(candidate):
            return os.path.normpath(candidate)
    return relative
