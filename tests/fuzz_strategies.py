"""Hypothesis strategies and checks shared by the fuzzing tests of bgc.

``tests/test_fuzz.py`` feeds the front end text of every kind; ``tests/test_fuzz_backends.py``
feeds models that get past it to the back ends.  Both draw expressions from ``expressions`` and
hold every ``BgcError`` to ``check_located``: each diagnostic points into a file bgc read.

``FUZZ_EXAMPLES`` (the environment variable ``BGC_FUZZ_EXAMPLES``, default 0: each test's own
bounded number) raises the number of examples for a campaign (``make fuzz``).
"""

from __future__ import annotations

import os
from pathlib import Path

from hypothesis import HealthCheck, Phase, settings
from hypothesis import strategies as st
from hypothesis.database import DirectoryBasedExampleDatabase

from bgc.diagnostics import BgcError

#: Examples per property in a fuzzing campaign; 0: each test keeps its bounded number (``make test``).
FUZZ_EXAMPLES = int(os.environ.get("BGC_FUZZ_EXAMPLES", "0") or 0)


#: Where a campaign keeps the examples it found failing, so that the next run tries them first.
DATABASE = Path(__file__).resolve().parent.parent / "build" / "hypothesis"


def examples(bounded: int) -> int:
    """``bounded`` examples in the test suite, ``BGC_FUZZ_EXAMPLES`` in a campaign."""
    return FUZZ_EXAMPLES or bounded


def fuzz_settings(bounded: int) -> settings:
    """The settings of a fuzzing property: in the test suite ``bounded`` examples, derandomized (the
    same examples on every run, no database, a failure shown as found); in a campaign new random
    examples, failures shrunk, with the database under ``build/``."""
    campaign = FUZZ_EXAMPLES > 0
    phases = tuple(Phase) if campaign else (Phase.explicit, Phase.reuse, Phase.generate)  # shrink in a campaign
    return settings(max_examples=examples(bounded), deadline=None, derandomize=not campaign, phases=phases,
                    database=DirectoryBasedExampleDatabase(str(DATABASE)) if campaign else None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                           HealthCheck.data_too_large])


def expressions(leaves, functions, operators=("+", "-", "*", "/", "^", "<", "==", "and", "or"),
                max_leaves: int = 6, matrices: bool = True):
    """Random expressions of the language over ``leaves``: binary operators, calls of
    ``functions`` with 0 to 3 arguments, negations, ``not``, and (with ``matrices``) matrix literals."""

    def extend(inner):
        binary = st.tuples(inner, st.sampled_from(operators), inner)
        call = st.tuples(st.sampled_from(functions), st.lists(inner, max_size=3))
        forms = [
            binary.map(lambda b: f"({b[0]} {b[1]} {b[2]})"),
            call.map(lambda c: f"{c[0]}({', '.join(c[1])})"),
            inner.map(lambda e: f"-{e}"),
            inner.map(lambda e: f"not {e}"),
        ]
        if matrices:
            matrix = st.lists(st.lists(inner, min_size=1, max_size=2), min_size=1, max_size=2)
            forms.append(matrix.map(lambda rows: "[" + ", ".join("[" + ", ".join(r) + "]" for r in rows) + "]"))
        return st.one_of(*forms)

    return st.recursive(leaves, extend, max_leaves=max_leaves)


def check_located(error: BgcError, text: str, path: str) -> None:
    """Every diagnostic points into a file bgc read, at a line of it, at a column >= 1."""
    sources = dict(getattr(error, "sources", {}) or {path: text})
    assert error.diagnostics, "a BgcError without diagnostics"
    for diagnostic in error.diagnostics:
        for span in [diagnostic.span, *(n.span for n in diagnostic.notes if n.span is not None)]:
            assert span is not None, f"no location: {diagnostic.message}"
            assert span.path in sources, (span, diagnostic.message)
            lines = sources[span.path].split("\n")
            assert 1 <= span.line <= len(lines) + 1, (span, diagnostic.message)
            assert span.column >= 1, (span, diagnostic.message)
            assert (span.end_line, span.end_column) >= (span.line, span.column), (span, diagnostic.message)
        assert diagnostic.message and diagnostic.message == diagnostic.message.strip()
        assert "Traceback" not in diagnostic.message
