"""The named limits of bgc's front end: what it reads before it refuses, with a located error.

Hostile or broken input (a file of a gigabyte, an expression nested ten thousand calls deep, a
number of a million digits) must give an error in a moment, never a hang or a ``RecursionError``.
Each limit is generous for real models -- a bond graph of 100,000 cells is about 800,000 short
statements and 20 MB of text -- and each is checked where it can be checked cheapest: the file
size before the file is read, the statements by a scan of the text before it is parsed, the
lengths, the bracket depth and the tokens of a statement on the token stream as the parser reads it
(so the error comes as soon as the limit is passed), the nesting of the parse tree before any of it
is built into sympy.
"""

from __future__ import annotations

__all__ = ["MAX_FILE_BYTES", "MAX_STATEMENTS", "MAX_EXPRESSION_TOKENS", "MAX_NESTING", "MAX_NUMBER_LENGTH",
           "MAX_TEXT_LENGTH"]

#: Largest model (or imported) file read, in bytes.
MAX_FILE_BYTES = 64 * 1024 * 1024
#: Most statements in one file, counted before parsing as the lines and the ';' that separate
#: statements on one line (blank lines and comments count: the count is an upper bound, found at once).
MAX_STATEMENTS = 2_000_000
#: Most tokens in one statement: a sum of 50,000 terms fits (longer sums: several statements, or
#: submodels); passing it is found within about a second of parsing.
MAX_EXPRESSION_TOKENS = 100_000
#: Deepest nesting of an expression: brackets and calls in the text, operators that do not chain
#: (``a + b + c`` is one level, ``a^b^c`` two, ``sin(cos(x))`` two).  Deeper expressions would
#: exhaust Python's stack in the symbolic algebra.
MAX_NESTING = 100
#: Longest number (a double has 17 significant digits; whole numbers of a dimension or port count fit too).
MAX_NUMBER_LENGTH = 1_000
#: Longest name, description or unit.
MAX_TEXT_LENGTH = 10_000
