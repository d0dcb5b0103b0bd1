"""Regenerate, or check, the golden generated code: ``python -m tools.regen [--check]``.

``make generate`` runs this module: for every ``models/*.bg`` it compiles the model (through
``bgc.pipeline.compile_file``) and rewrites ``generated/<model>/`` (only files whose bytes
change; stale files removed).  It is the only way goldens change, so a golden diff in a commit
records what a compiler change did to real output.  ``--check`` writes nothing: it compares the
fresh output with ``generated/`` byte for byte and prints a unified diff of each difference,
exiting 1 if there is any; a missing golden is a difference, never created by the check.
"""

from __future__ import annotations

import argparse
import difflib
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from bgc.codegen import compile_system, write_files
from bgc.diagnostics import BgcError, render_all

__all__ = ["compare_tree", "regenerate", "main", "HINT", "DIFF_LINES"]

HINT = 'run "make generate" and review the diff'
DIFF_LINES = 40  # lines of unified diff shown per differing file


def compare_tree(expected_dir: str | Path, actual_files: Mapping[str, str], max_lines: int = DIFF_LINES) -> list[str]:
    """The differences between the files in ``expected_dir`` and ``actual_files`` (name -> text).

    One entry per differing file, in name order: a unified diff (first ``max_lines`` lines) for
    changed content, a one-line message for a missing or an unexpected file.  Empty if identical."""
    expected_dir = Path(expected_dir)
    present = sorted(p.name for p in expected_dir.iterdir() if p.is_file()) if expected_dir.is_dir() else []
    differences = []
    for name in sorted(set(present) | set(actual_files)):
        path = expected_dir / name
        if name not in actual_files:
            differences.append(f"{path}: unexpected file (no longer generated)")
        elif name not in present:
            differences.append(f"{path}: missing golden file")
        else:
            diff = _diff(path, actual_files[name], max_lines)
            if diff:
                differences.append(diff)
    return differences


def regenerate(models_dir: str | Path, generated_dir: str | Path, check: bool,
               compile_file: Callable[[str], object], out=None) -> int:
    """Compile every ``models_dir/*.bg`` and write (or check) ``generated_dir/<model>/``.

    Returns the exit status: 0 if everything was written or matched, 1 if ``check`` found
    differences."""
    out = out or sys.stdout  # looked up at call time, so redirection (and pytest's capsys) works
    models = sorted(Path(models_dir).glob("*.bg"))
    differences, seen = [], set()
    for model in models:
        files = compile_system(compile_file(model.as_posix()), "all")
        stem = Path(next(iter(files))).stem
        seen.add(stem)
        target = Path(generated_dir) / stem
        if check:
            differences += compare_tree(target, files)
        else:
            for name in write_files(target, files, remove_stale=True):
                print(f"wrote {(target / name).as_posix()}", file=out)
    if check:
        differences += _orphans(Path(generated_dir), seen)
        for difference in differences:
            print(difference, file=out)
        if differences:
            print(f"{len(differences)} generated file(s) differ: {HINT}", file=out)
    return 1 if check and differences else 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.regen", description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with generated/ instead of writing")
    parser.add_argument("--models", default="models", help="directory of the .bg models (default: models)")
    parser.add_argument("--out", default="generated", help="directory of the goldens (default: generated)")
    args = parser.parse_args(argv)
    try:
        from bgc.pipeline import compile_file  # the equations stage's entry point
    except ImportError as error:
        print(f"tools.regen: the pipeline is not available ({error})", file=sys.stderr)
        return 2
    try:
        return regenerate(args.models, args.out, args.check, compile_file)
    except BgcError as error:
        sys.stderr.write(render_all(error, getattr(error, "sources", {})))
        return 2


# ---- helpers --------------------------------------------------------------------------------


def _diff(path: Path, actual: str, max_lines: int) -> str:
    expected = path.read_bytes().decode("utf-8", errors="replace")
    if expected == actual:
        return ""
    lines = list(difflib.unified_diff(expected.splitlines(keepends=True), actual.splitlines(keepends=True),
                                      fromfile=f"{path.as_posix()} (golden)", tofile=f"{path.as_posix()} (generated)"))
    if not lines:  # differences that splitlines hides (line endings)
        lines = [f"{path.as_posix()}: differs in line endings or bytes\n"]
    shown = [line if line.endswith("\n") else line + "\n" for line in lines[:max_lines]]
    if len(lines) > max_lines:
        shown.append(f"... ({len(lines) - max_lines} more diff lines)\n")
    return "".join(shown).rstrip("\n")


def _orphans(generated_dir: Path, seen: set[str]) -> list[str]:
    if not generated_dir.is_dir():
        return []
    return [f"{d.as_posix()}: golden directory without a model in models/"
            for d in sorted(generated_dir.iterdir()) if d.is_dir() and d.name not in seen]


if __name__ == "__main__":
    sys.exit(main())
