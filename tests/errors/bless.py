"""Regenerate the expected stderr of every error case: ``python tests/errors/bless.py [CASE ...]``.

Each ``tests/errors/<case>.bg`` is a model with mistakes; ``<case>.stderr`` is exactly what
``bgc check tests/errors/<case>.bg`` must print, run from the repository root (``bgc equations``
for a case whose first line starts with ``# bgc equations``: errors of the equation stage).  The test
(``tests/test_errors.py``) never writes these files: a missing or different golden fails it.  Run
this script deliberately after changing a message, then read every changed ``.stderr`` with
``git diff tests/errors``: the message must help, and the caret must sit under the right token.

With case names (``syntax_missing_end``, or paths), only those goldens are rewritten.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent


def command(case: Path) -> str:
    """``check``, or ``equations`` for a case of the equation stage (first line ``# bgc equations``)."""
    return "equations" if case.read_text(encoding="utf-8", errors="replace").startswith("# bgc equations") else "check"


def check(case: Path) -> subprocess.CompletedProcess[str]:
    """Run ``bgc check`` on one case the way the test does: from the root, with a relative path."""
    return subprocess.run([sys.executable, "-m", "bgc", command(case), str(case.relative_to(ROOT))],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)


def main(names: list[str]) -> int:
    cases = [HERE / f"{Path(n).stem}.bg" for n in names] if names else sorted(HERE.glob("*.bg"))
    for case in cases:
        result = check(case)
        if result.returncode != 2 or "Traceback" in result.stderr:
            print(f"{case.name}: exit code {result.returncode}, not blessed:\n{result.stderr}", file=sys.stderr)
            return 1
        golden = case.with_suffix(".stderr")
        old = golden.read_text(encoding="utf-8") if golden.exists() else None
        if old != result.stderr:
            golden.write_text(result.stderr, encoding="utf-8")
            print(f"{'updated' if old is not None else 'created'} {golden.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
