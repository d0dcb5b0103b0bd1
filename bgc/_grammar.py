"""Where the grammar file is: ``grammar/`` of the source tree, or the package data of a wheel."""

from __future__ import annotations

from pathlib import Path

GRAMMAR_NAME = "bondgraph.lark"


def grammar_path() -> Path:
    """The path of ``bondgraph.lark``; the wheel maps ``grammar/`` into ``bgc/grammar/``."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "grammar" / GRAMMAR_NAME, here.parent / "grammar" / GRAMMAR_NAME):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"bgc installation is broken: {GRAMMAR_NAME} not found")
