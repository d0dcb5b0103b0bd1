"""Syntax: the lark parser built from ``grammar/bondgraph.lark``, and syntax errors worded for people.

A newline inside brackets or after an operator continues the line (``_LineContinuation``).  A
syntax error is reported with what would have been accepted, in words; recovery blanks the
broken statement and parses again, so one run reports every independent syntax error.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache

from lark import Lark, Token, Tree
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken
from lark.lexer import PatternStr

from ._grammar import grammar_path
from .diagnostics import Diagnostic, Note, Reporter, Span
from .limits import MAX_EXPRESSION_TOKENS, MAX_NESTING, MAX_NUMBER_LENGTH, MAX_TEXT_LENGTH

__all__ = ["parser", "MAX_SYNTAX_ERRORS", "LimitExceeded"]

MAX_SYNTAX_ERRORS = 20


class LimitExceeded(Exception):
    """A limit of ``bgc.limits`` passed at ``token``: the parse stops there with this message."""

    def __init__(self, message: str, token: Token):
        super().__init__(message)
        self.message, self.token = message, token


class _LineContinuation:
    """Post-lexer: a newline inside brackets, or after an operator or comma, continues the line.

    It also enforces the limits the token stream shows (``bgc.limits``): the length of a token, the
    depth of brackets and the tokens of one statement."""

    always_accept = ("_NL",)
    _OPEN = {"LPAR", "LSQB"}
    _CLOSE = {"RPAR", "RSQB"}
    _CONTINUES = {"COMMA", "PLUS", "MINUS", "STAR", "SLASH", "POW", "EQUAL", "COMPARE", "COLON",
                  "AND", "OR", "NOT"}

    def process(self, stream: Iterator[Token]) -> Iterator[Token]:
        depth = tokens = 0
        previous: Token | None = None
        for token in stream:
            _check_length(token)
            tokens += 1
            if tokens > MAX_EXPRESSION_TOKENS:
                raise LimitExceeded(f"statement too large: more than {MAX_EXPRESSION_TOKENS:,} tokens", token)
            if token.type in self._OPEN:
                depth += 1
                if depth > MAX_NESTING:
                    raise LimitExceeded(f"expression nested too deeply: more than {MAX_NESTING} brackets", token)
            elif token.type in self._CLOSE:
                depth = max(0, depth - 1)
            elif token.type == "_NL" and (depth or (previous is not None and previous.type in self._CONTINUES)):
                continue
            if token.type in _STATEMENT_ENDS:
                tokens = 0
            previous = token
            yield token


_STATEMENT_ENDS = {"_NL", "SEMICOLON"}
_NUMBERS = {"NUMBER", "INT", "SIGNED_EXPONENT"}
_TEXTS = {"NAME": "name", "STRING": "description", "UNIT": "unit"}


def _check_length(token: Token) -> None:
    """A number of at most MAX_NUMBER_LENGTH characters; a name, description or unit of MAX_TEXT_LENGTH."""
    if token.type in _NUMBERS and len(token) > MAX_NUMBER_LENGTH:
        raise LimitExceeded(f"number too long: {len(token):,} characters, more than {MAX_NUMBER_LENGTH:,}", token)
    if token.type in _TEXTS and len(token) > MAX_TEXT_LENGTH:
        raise LimitExceeded(f"{_TEXTS[token.type]} too long: {len(token):,} characters, more than "
                            f"{MAX_TEXT_LENGTH:,}", token)


@lru_cache(maxsize=1)
def parser() -> Lark:
    """The LALR parser for files (start rule ``start``) and unit texts (start rule ``unit``)."""
    return Lark(
        grammar_path().read_text(encoding="utf-8"),
        parser="lalr",
        lexer="contextual",
        start=["start", "unit"],
        propagate_positions=True,
        maybe_placeholders=True,
        postlex=_LineContinuation(),
    )



# ---- syntax errors --------------------------------------------------------------------------

_TERMINAL_WORDS = {
    "NAME": "a name", "INT": "a whole number", "NUMBER": "a number",
    "STRING": 'a description in "double quotes"', "UNIT": "a unit in [ ]",
    "_NL": "end of line", "SEMICOLON": "end of line", "$END": "end of file", "ARROW": "'->'",
    "COMPARE": "a comparison", "POW": "'^'", "TRIGGER": "'rising', 'falling', 'crossing' or 'at'",
    "SIGNED_EXPONENT": "an exponent",
}
#: Groups of terminals named by one phrase: (phrase, terminals that must all be expected, terminals it covers).
_GROUPS = (
    ("a statement", {"PARAM", "INPUT", "SIGNAL", "DER", "INIT", "MODE", "PORT", "OUTPUT", "BOND", "WHEN",
                     "NAME", "INT"}, set()),
    ("an expression", {"NUMBER", "NAME", "LPAR"}, {"MINUS", "PLUS", "NOT", "LSQB"}),
    ("an operator", {"PLUS", "MINUS", "STAR", "SLASH"}, {"POW", "COMPARE", "AND", "OR", "DOT", "LPAR"}),
)
_LINE_END = {"_NL", "SEMICOLON"}
_STATEMENT_KEYWORDS = {"PARAM", "INPUT", "SIGNAL", "DER", "INIT", "MODE", "PORT", "OUTPUT", "BOND", "WHEN"}
_BOUNDARIES = {"_end", "model", "import_stmt"}  # parse-tree nodes that end a statement


def _describe_terminal(name: str) -> str:
    if name in _TERMINAL_WORDS:
        return _TERMINAL_WORDS[name]
    terminal = next((t for t in parser().terminals if t.name == name), None)
    if terminal is not None and isinstance(terminal.pattern, PatternStr):
        return f"'{terminal.pattern.value}'"
    return name.lower()


def _describe_expected(expected: set[str], end_word: str = "end of file") -> str:
    """What the parser would have accepted, in words: groups first, single tokens, then line ends."""
    names = set(expected)
    if "UNIT_OP" in names:
        names = (names - {"UNIT_OP"}) | {"STAR", "SLASH"}
    words: list[str] = []
    for phrase, required, covered in _GROUPS:
        if required <= names:
            names -= required | covered
            words.append(phrase)
    ends = []
    if "$END" in names:
        ends.append(end_word)
    elif names & _LINE_END and "a statement" not in words:
        ends.append("end of line")
    names -= _LINE_END | {"$END"}
    words += sorted({_describe_terminal(n) for n in names}) + ends
    if not words:
        return "nothing more"
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]


def _show_character(char: str) -> str:
    return f"'{char}'" if char.isprintable() else f"U+{ord(char):04X}"


def _end_of_text(text: str, path: str) -> Span:
    """The place just after the last character that is not white space."""
    content = text.rstrip()
    line = content.count("\n") + 1
    return Span.point(path, line, len(content) - (content.rfind("\n") + 1) + 1)


def _start_of(value) -> int | None:
    if isinstance(value, Token):
        return value.start_pos
    if isinstance(value, Tree) and not value.meta.empty:
        return value.meta.start_pos
    return None


def _end_line_of(value) -> int | None:
    if isinstance(value, Token):
        return value.end_line
    if isinstance(value, Tree) and not value.meta.empty:
        return value.meta.end_line
    return None


@dataclass(frozen=True)
class _SyntaxProblem:
    """One syntax error: its diagnostic and the text range to blank before parsing again."""

    diagnostic: Diagnostic
    skip: tuple[int, int] | None  # None: nothing sensible follows (end of file)


class _SyntaxAnalysis:
    """Reads a lark error and the parser state at it: what was found, expected, and why."""

    def __init__(self, error: UnexpectedInput, text: str, path: str, start: str = "start"):
        self.error, self.text, self.path = error, text, path
        self.token = error.token if isinstance(error, UnexpectedToken) else None
        self.at_end = isinstance(error, UnexpectedEOF) or (self.token is not None and self.token.type == "$END")
        if isinstance(error, UnexpectedCharacters):
            self.position = error.pos_in_stream
        elif self.token is not None and not self.at_end:
            self.position = self.token.start_pos
        else:
            self.position = len(text)
        interactive = self._state_before(start) if isinstance(error, UnexpectedToken) else None
        interactive = interactive or getattr(error, "interactive_parser", None)
        self.stack = list(interactive.parser_state.value_stack) if interactive is not None else []
        self.expected = (set(interactive.accepts()) if interactive is not None
                         else set(getattr(error, "expected", None) or getattr(error, "allowed", None) or ()))
        self.statement = self._statement()

    def _state_before(self, start: str):
        """The parser just before it read the offending token.

        When lark reports an unexpected token, it has already reduced what it read as far as that
        token allowed, and the tokens it still accepts then are fewer than the ones it accepted
        before (after '= 5', an operator as well as the end of line).  Parsing again up to the token
        gives the state whose accepted tokens are the ones to list.
        """
        interactive = parser().parse_interactive(self.text, start=start)
        try:
            for token in interactive.iter_parse():
                if token.start_pos >= self.position:
                    return interactive
        except UnexpectedInput:
            return None
        return interactive if self.at_end else None

    def _statement(self) -> list:
        """The values parsed so far of the statement the error is in."""
        part: list = []
        for value in reversed(self.stack):
            if isinstance(value, Tree) and str(value.data) in _BOUNDARIES:
                break
            part.append(value)
        return part[::-1]

    def problem(self) -> _SyntaxProblem:
        span, what = self._found()
        message = f"unexpected {what}, expected {_describe_expected(self.expected)}"
        return _SyntaxProblem(Diagnostic(message, span, tuple(self._notes())), self._skip())

    def found_text(self) -> str:
        """What the parser found, in words."""
        return self._found()[1]

    def _found(self) -> tuple[Span, str]:
        if isinstance(self.error, UnexpectedCharacters):
            char = self.text[self.error.pos_in_stream]
            return Span.point(self.path, self.error.line, self.error.column), f"character {_show_character(char)}"
        if self.at_end or self.token is None:
            return _end_of_text(self.text, self.path), "end of file"
        token = self.token
        if token.type == "_NL":
            return Span.point(self.path, token.line, token.column), "end of line"
        width = (token.end_column - token.column) if token.end_line == token.line else 1
        return Span.point(self.path, token.line, token.column, width), f"'{token.value}'"

    # -- hints for the mistakes people actually make --
    def _notes(self) -> list[Note]:
        notes = self._continuation_notes() + self._model_end_notes()
        kind = "$END" if self.at_end else (self.token.type if self.token is not None else "")
        expected = self.expected
        if "ARROW" in expected and kind in ("COMPARE", "MINUS", "EQUAL", "NAME"):
            notes.append(Note("a bond is written 'bond tail -> head' ('->|' or '|->' to fix the causal stroke)"))
        elif kind == "EQUAL" and "NAME" in expected:
            notes.append(Note("declare a value with 'param x = ...', a signal with 'signal x = ...'; "
                              "an element is written 'KIND name = value' or 'KIND name: relation'"))
        elif kind == "UNIT":
            notes.append(Note("a unit may follow the value of a param, input, signal, der or output; "
                              "give an element's value a unit through a parameter"))
        elif kind == "IMPORT" and "END" in expected:
            notes.append(Note("imports go at the top level of a file, outside any model"))
        elif kind in _STATEMENT_KEYWORDS and "_NL" in expected:
            notes.append(Note("write one statement per line, or separate statements with ';'"))
        if isinstance(self.error, UnexpectedCharacters) and self.text[self.position] == '"':
            notes.append(Note('a description in "double quotes" must end on the same line'))
        return notes

    def _continuation_notes(self) -> list[Note]:
        """Why a statement ran on into the next line: an open bracket or a trailing operator."""
        line = self.text.count("\n", 0, self.position) + 1
        opened = [v for v in self.statement if isinstance(v, Token) and v.type in ("LPAR", "LSQB")]
        if opened and opened[-1].line < line:
            bracket = opened[-1]
            return [Note(f"the '{bracket}' opened here is never closed",
                         Span.point(self.path, bracket.line, bracket.column))]
        before = [v for v in self.statement if _end_line_of(v) is not None and _end_line_of(v) < line]
        last = before[-1] if before else None
        if isinstance(last, Token) and last.type in _LineContinuation._CONTINUES and not self.at_end:
            return [Note(f"a line that ends with '{last}' continues on the next line",
                         Span.point(self.path, last.line, last.column, len(last)))]
        return []

    def _model_end_notes(self) -> list[Note]:
        if "END" not in self.expected or not (self.at_end or (self.token is not None and self.token.type == "MODEL")):
            return []
        names = [b for a, b in zip(self.stack, self.stack[1:], strict=False)
                 if isinstance(a, Token) and a.type == "MODEL" and isinstance(b, Token)]
        if not names:
            return [Note("every 'model' needs a closing 'end'")]
        name = names[-1]
        span = Span.point(self.path, name.line, name.column, len(name))
        if self.at_end:
            return [Note(f"model '{name}' has no closing 'end'", span)]
        return [Note(f"model '{name}' is not closed by 'end' before the next 'model' (models cannot be nested)",
                     span)]

    # -- recovery --
    def _skip(self) -> tuple[int, int] | None:
        """The text to blank: the broken statement (its lines up to the error's), not a model header."""
        if self.at_end:
            return None
        text, position = self.text, self.position
        line_start = text.rfind("\n", 0, position) + 1
        line_end = text.find("\n", position)
        line_end = len(text) if line_end < 0 else line_end
        starts = [s for s in map(_start_of, self.statement) if s is not None]
        in_header = any(isinstance(v, Token) and v.type in ("MODEL", "END") for v in self.statement)
        start = position if in_header or not starts else starts[0]
        if start < line_start and not text[line_start:position].strip():
            return start, line_start  # the error begins a new line: the statement ended before it
        return start, line_end


def _blank(text: str, start: int, stop: int) -> str:
    """``text`` with the characters in [start, stop) turned into spaces, keeping every position."""
    middle = "".join(c if c == "\n" else " " for c in text[start:stop])
    return text[:start] + middle + text[stop:]


def _parse_recovering(text: str, path: str, reporter: Reporter) -> Tree | None:
    """Parse; on a syntax error, report it, blank the broken statement and go on, so all are found."""
    attempt = text
    reported: set[Span] = set()
    for _ in range(MAX_SYNTAX_ERRORS):
        try:
            return parser().parse(attempt, start="start")
        except LimitExceeded as limit:  # nothing after it is read: report it, and what came before
            token = limit.token
            width = token.end_column - token.column if token.end_line == token.line else 1
            reporter.diagnostics.append(Diagnostic(limit.message, Span.point(path, token.line, token.column, width)))
            return None
        except UnexpectedInput as error:
            problem = _SyntaxAnalysis(error, attempt, path).problem()
            if problem.diagnostic.span not in reported:
                reported.add(problem.diagnostic.span)
                reporter.diagnostics.append(problem.diagnostic)
            if problem.skip is None:
                return None
            blanked = _blank(attempt, *problem.skip)
            if blanked == attempt:
                return None
            attempt = blanked
    return None


