"""'did you mean ...?' for a name the user mistyped: the closest of the names that exist."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["did_you_mean", "unknown"]


def did_you_mean(name: str, candidates: Iterable[str]) -> str:
    """``"; did you mean 'omega'?"`` for the closest candidate, or ``""`` if none is close."""
    close = difflib.get_close_matches(name, sorted(set(candidates)), n=1, cutoff=0.6)
    return f"; did you mean '{close[0]}'?" if close else ""


def unknown(what: str, name: str, candidates: Iterable[str]) -> str:
    """``"unknown input 'a_x'; did you mean 'a_g'? (inputs: a_g)"``: the message for a name not found."""
    names = list(candidates)
    have = ", ".join(names) if names else "none"
    return f"unknown {what} '{name}'{did_you_mean(name, names)} ({what}s: {have})"
