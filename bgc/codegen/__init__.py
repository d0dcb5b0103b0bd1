"""Code generation: an ``OdeSystem`` -> standalone Python and C99 source text.

``compile_system`` runs the stage: names (``names.py``) -> printed context (``context.py``, with
the records of ``records.py``, expressions printed by ``printers.py``) -> files (``render.py`` and
``bgc/templates``); with ``main=True`` also the C simulation driver ``<model>_main.c``
(``driver.py``, ``templates/c/main.c.j2``).  ``write_files`` puts them in a directory, touching
only files whose content changed, so ``make`` and ``bgc.build`` see no needless changes.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from ..collection import fewer_collections
from ..ode import OdeSystem
from .names import NameTable, build_names

__all__ = ["compile_system", "write_files", "build_names", "NameTable", "TARGETS"]


def __getattr__(name: str):
    # the printers and templates load on first use, so that the front end reads names.py cheaply
    if name == "TARGETS":
        from .context import TARGETS

        return TARGETS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@fewer_collections
def compile_system(system: OdeSystem, target: str = "all", main: bool = False) -> dict[str, str]:
    """Generate the files of ``target`` ("python", "c" or "all"): relative file name -> text.

    ``main`` adds the standalone C simulation driver ``<model>_main.c``; it needs the C target."""
    from .context import TARGETS, build_context, common_subexpressions
    from .driver import build_driver_context
    from .render import render, render_driver

    targets = TARGETS if target == "all" else (target,)
    if any(t not in TARGETS for t in targets):
        raise ValueError(f"unknown target {target!r}; expected 'python', 'c' or 'all'")
    if main and "c" not in targets:
        raise ValueError("the simulation driver (main=True) is C: use target 'c' or 'all'")
    names = build_names(system)
    common = common_subexpressions(system, names)  # the same for every target
    files: dict[str, str] = {}
    for t in targets:
        ctx = build_context(system, names, t, common)
        files.update(render(ctx))
        if main and t == "c":
            files.update(render_driver(ctx, build_driver_context(ctx, system)))
    return dict(sorted(files.items()))


def write_files(directory: str | Path, files: Mapping[str, str], remove_stale: bool = False) -> list[str]:
    """Write ``files`` under ``directory`` where their content differs; return what changed.

    With ``remove_stale``, regular files in ``directory`` that are not in ``files`` are deleted
    (listed in the result too), so a regenerated directory holds exactly the generated files."""
    root = Path(directory)
    root.mkdir(parents=True, exist_ok=True)
    changed = []
    for name in sorted(files):
        path = root / name
        data = files[name].encode("utf-8")
        if not path.is_file() or path.read_bytes() != data:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
            changed.append(name)
    if remove_stale:
        for path in sorted(p for p in root.iterdir() if p.is_file() and p.name not in files):
            path.unlink()
            changed.append(path.name)
    return changed
