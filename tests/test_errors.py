"""Every error message of the front end, tested as text.

Each ``tests/errors/<case>.bg`` holds a model with mistakes, and ``<case>.stderr`` the exact
output of ``bgc check tests/errors/<case>.bg`` run from the repository root (``bgc equations`` for a case
whose first line starts with ``# bgc equations``: the singular loops and moduli of the equation stage): the
``file:line:col: error: message`` lines, the source lines with their carets, the notes, the
count.  A missing golden fails; regenerate them deliberately with ``python tests/errors/bless.py``
and review the diff.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from bgc import cli

ROOT = Path(__file__).resolve().parent.parent
ERRORS = ROOT / "tests" / "errors"
CASES = sorted(ERRORS.glob("*.bg"))

def _command(case: Path) -> str:
    """``check``; ``equations`` for the errors of the equation stage (first line ``# bgc equations``)."""
    return "equations" if case.read_text(encoding="utf-8", errors="replace").startswith("# bgc equations") else "check"


def _check(case: Path, capsys, monkeypatch) -> tuple[int, str, str]:
    """``bgc check`` (or ``equations``) on ``case`` from the repository root, in this process (the
    command line's own entry point; ``test_cli_promise`` runs ``python -m bgc`` as a program)."""
    monkeypatch.chdir(ROOT)
    capsys.readouterr()
    code = cli.main([_command(case), str(case.relative_to(ROOT))])
    out, err = capsys.readouterr()
    return code, out, err


def test_there_are_cases():
    assert len(CASES) >= 60, "tests/errors lost its cases"


@pytest.mark.parametrize("case", CASES, ids=[c.stem for c in CASES])
def test_error_message(case: Path, capsys, monkeypatch):
    golden = case.with_suffix(".stderr")
    assert golden.exists(), (f"no golden {golden.relative_to(ROOT)}: run 'python tests/errors/bless.py "
                             f"{case.stem}' and review what it writes")
    code, stdout, stderr = _check(case, capsys, monkeypatch)
    assert "Traceback" not in stderr, stderr
    assert code == 2, f"exit code {code}\n{stderr}"
    assert stdout == ""
    assert stderr == golden.read_text(encoding="utf-8"), (
        f"stderr of 'bgc check {case.relative_to(ROOT)}' differs from {golden.name}; if the change is "
        f"intended, run 'python tests/errors/bless.py {case.stem}' and review the diff")


def test_every_golden_has_its_case():
    orphans = [g.name for g in ERRORS.glob("*.stderr") if not g.with_suffix(".bg").exists()]
    assert orphans == []


def test_every_message_has_the_compiler_shape():
    """The first line of each diagnostic is exactly 'file:line:col: error: message'."""
    for golden in ERRORS.glob("*.stderr"):
        lines = golden.read_text(encoding="utf-8").splitlines()
        assert lines[0].startswith("tests/errors/"), golden.name
        head, line, column, rest = lines[0].split(":", 3)
        assert head.endswith(".bg") and int(line) >= 1 and int(column) >= 1, lines[0]
        assert rest.startswith(" error: "), lines[0]
        assert lines[-1].endswith("generated."), golden.name
