"""The small language of a study's user text: ``F_c=1000:8000:15``, ``L=normal(1e-3, 5%)``,
``t1=event(1)``, ``absmax(f1, 50, 60)``.

A hand-written tokenizer and recursive reader, no eval: the text can only be a name, an optional
``NAME=``, and a call of a known function on numbers, names and percentages, or a range or list of
numbers.  Every mistake is a ``SweepError`` that quotes the text and says what was expected.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from ..diagnostics import BgcError, Diagnostic

__all__ = ["SweepError", "Call", "Percent", "parse_call", "parse_values", "split_assignment", "NAME"]

#: a parameter, state or output name: identifiers joined by dots (``J1_disk.p``)
NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*")
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_TOKEN = re.compile(rf"\s*(?:(?P<number>{_NUMBER.pattern})|(?P<name>{NAME.pattern})|(?P<symbol>[(),%:=]))")


class SweepError(BgcError):
    """A study that cannot be run as given (a malformed option, an unknown name); a user-facing message."""

    def __init__(self, message: str):
        super().__init__([Diagnostic(message, None)])


@dataclass(frozen=True)
class Percent:
    """``5%``: a share of another argument (a spread relative to a nominal value)."""

    value: float


@dataclass(frozen=True)
class Call:
    """``name(arg, ...)``: its arguments are numbers (float), ``Percent`` or names (str)."""

    function: str
    arguments: tuple


def _tokens(text: str, what: str) -> list[tuple[str, str]]:
    tokens, position = [], 0
    while position < len(text.rstrip()):
        found = _TOKEN.match(text, position)
        if found is None:
            raise SweepError(f"{what} '{text}': unexpected '{text[position:].strip()[:1]}' at column "
                             f"{position + len(text[position:]) - len(text[position:].lstrip()) + 1}")
        kind = found.lastgroup
        tokens.append((kind, found.group(kind)))
        position = found.end()
    return tokens


def _number(token: str, text: str, what: str) -> float:
    value = float(token)
    if not math.isfinite(value):
        raise SweepError(f"{what} '{text}': {token} is not a finite number")
    return value


def split_assignment(text: str, what: str) -> tuple[str, str]:
    """``NAME=REST`` -> (NAME, REST); the name must be a valid (dotted) identifier."""
    name, sep, rest = text.partition("=")
    name = name.strip()
    if not sep or not rest.strip():
        raise SweepError(f"{what} expects NAME=..., got '{text}'")
    if not NAME.fullmatch(name):
        raise SweepError(f"{what} '{text}': '{name}' is not a name")
    return name, rest.strip()


def parse_call(text: str, what: str, functions: dict[str, str]) -> Call:
    """``function(arg, ...)`` with ``function`` among ``functions`` (name -> its signature, for messages)."""
    tokens = _tokens(text, what)
    known = ", ".join(f"{name}({signature})" for name, signature in functions.items())
    if len(tokens) < 3 or tokens[0][0] != "name" or tokens[1] != ("symbol", "(") or tokens[-1] != ("symbol", ")"):
        raise SweepError(f"{what} '{text}': expected one of {known}")
    function = tokens[0][1]
    if function not in functions:
        raise SweepError(f"{what} '{text}': unknown function '{function}'; expected one of {known}")
    return Call(function, tuple(_arguments(tokens[2:-1], text, what)))


def _arguments(tokens: list[tuple[str, str]], text: str, what: str) -> list:
    """Comma-separated numbers, percentages and names."""
    arguments, k = [], 0
    while k < len(tokens):
        kind, token = tokens[k]
        if kind == "number":
            value = _number(token, text, what)
            if k + 1 < len(tokens) and tokens[k + 1] == ("symbol", "%"):
                arguments.append(Percent(value))
                k += 1
            else:
                arguments.append(value)
        elif kind == "name":
            arguments.append(token)
        else:
            raise SweepError(f"{what} '{text}': unexpected '{token}' where an argument was expected")
        k += 1
        if k < len(tokens):
            if tokens[k] != ("symbol", ","):
                raise SweepError(f"{what} '{text}': expected ',' between arguments, got '{tokens[k][1]}'")
            k += 1
            if k == len(tokens):
                raise SweepError(f"{what} '{text}': an argument is missing after the last ','")
    return arguments


def parse_values(text: str, what: str) -> tuple[float, ...]:
    """``START:STOP:COUNT`` (COUNT evenly spaced values, both ends included) or ``V1,V2,...``."""
    if ":" in text:
        parts = [p.strip() for p in text.split(":")]
        if len(parts) != 3 or not all(_NUMBER.fullmatch(p) for p in parts):
            raise SweepError(f"{what} '{text}': expected START:STOP:COUNT (e.g. 1000:8000:15) or a list V1,V2,...")
        start, stop = (_number(p, text, what) for p in parts[:2])
        if not re.fullmatch(r"\+?\d+", parts[2]) or int(parts[2]) < 1:
            raise SweepError(f"{what} '{text}': the count {parts[2]} must be a whole number of at least 1")
        count = int(parts[2])
        if count == 1:
            return (start,)
        step = (stop - start) / (count - 1)
        return tuple(stop if k == count - 1 else start + k * step for k in range(count))
    parts = [p.strip() for p in text.split(",")]
    if not all(_NUMBER.fullmatch(p) for p in parts):
        bad = next(p for p in parts if not _NUMBER.fullmatch(p))
        raise SweepError(f"{what} '{text}': '{bad}' is not a number; expected START:STOP:COUNT or V1,V2,...")
    return tuple(_number(p, text, what) for p in parts)
