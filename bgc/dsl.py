"""Text to IR: parse a ``.bg`` file with the lark grammar and build ``ir.SourceFile``.

The grammar (``grammar/bondgraph.lark``) is the only source of syntax.  ``ToIR`` is a lark
``Transformer`` that turns the parse tree into the frozen records of ``bgc.ir`` and expressions
into sympy through the closed function table of ``bgc.expr`` -- no ``eval``, no ``sympify``.
Syntax errors are recovered from line by line so that one run reports all of them.
"""

from __future__ import annotations

from collections.abc import Iterator
from fractions import Fraction
from functools import lru_cache

import sympy
from lark import Lark, Token, Transformer, Tree, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken, VisitError
from lark.lexer import PatternStr

from . import ir
from ._grammar import grammar_path
from .diagnostics import Diagnostic, Note, Reporter, Span
from .expr import CONSTANTS, FUNCTIONS, TIME_SYMBOL, symbol
from .units import UNIT_FUNCTIONS, is_known_unit

__all__ = ["parse", "parser", "RESERVED_NAMES"]

#: Names a user may not declare: the time, constants, and the prefix of generated temporaries.
RESERVED_NAMES = frozenset({"t", "pi", "der", "self"})
MAX_SYNTAX_ERRORS = 20


class _LineContinuation:
    """Post-lexer: a newline inside brackets, or after an operator or comma, continues the line."""

    always_accept = ("_NL",)
    _OPEN = {"LPAR", "LSQB"}
    _CLOSE = {"RPAR", "RSQB"}
    _CONTINUES = {"COMMA", "PLUS", "MINUS", "STAR", "SLASH", "POW", "EQUAL", "COMPARE", "COLON",
                  "AND", "OR", "NOT"}

    def process(self, stream: Iterator[Token]) -> Iterator[Token]:
        depth = 0
        previous: Token | None = None
        for token in stream:
            if token.type in self._OPEN:
                depth += 1
            elif token.type in self._CLOSE:
                depth = max(0, depth - 1)
            elif token.type == "_NL" and (depth or (previous is not None and previous.type in self._CONTINUES)):
                continue
            previous = token
            yield token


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


def parse(text: str, path: str) -> ir.SourceFile:
    """Parse one file into its ``SourceFile``; raises ``BgcError`` with every problem found."""
    reporter = Reporter()
    tree = _parse_recovering(text, path, reporter)
    reporter.check()
    try:
        source = _ToIR(path, reporter).transform(tree)
    except VisitError as error:  # a bug in the transformer must not pass as a user error
        raise error.orig_exc from error
    reporter.check()
    return source


# ---- syntax errors --------------------------------------------------------------------------

_TERMINAL_WORDS = {
    "NAME": "a name", "INT": "a whole number", "NUMBER": "a number",
    "STRING": 'a description in "double quotes"', "UNIT": "a unit in [ ]",
    "_NL": "end of line", "$END": "end of file", "ARROW": "'->'", "COMPARE": "a comparison",
    "POW": "'^'", "TRIGGER": "'rising', 'falling', 'crossing' or 'at'", "UNIT_OP": "'*' or '/'",
    "SIGNED_EXPONENT": "an exponent",
}
_EXPRESSION_START = {"NUMBER", "NAME", "LPAR"}


def _describe_terminal(name: str) -> str:
    if name in _TERMINAL_WORDS:
        return _TERMINAL_WORDS[name]
    terminal = next((t for t in parser().terminals if t.name == name), None)
    if terminal is not None and isinstance(terminal.pattern, PatternStr):
        return f"'{terminal.pattern.value}'"
    return name.lower()


def _describe_expected(expected: set[str]) -> str:
    names = set(expected)
    words: list[str] = []
    if _EXPRESSION_START <= names:
        names -= _EXPRESSION_START | {"MINUS", "PLUS", "NOT", "LSQB"}
        words.append("an expression")
    words += sorted({_describe_terminal(n) for n in names})
    if len(words) == 1:
        return words[0]
    return ", ".join(words[:-1]) + " or " + words[-1]


def _end_of_text(text: str, path: str) -> Span:
    lines = text.split("\n")
    return Span.point(path, len(lines), len(lines[-1]) + 1)


def _syntax_diagnostic(error: UnexpectedInput, text: str, path: str) -> Diagnostic:
    notes: list[Note] = []
    if isinstance(error, UnexpectedCharacters):
        char = text[error.pos_in_stream]
        span = Span.point(path, error.line, error.column)
        expected = set(error.allowed or ())
        what = f"character '{char}'"
        if char == "\t":
            what = "tab character"
    else:
        token = error.token if isinstance(error, UnexpectedToken) else None
        expected = set(getattr(error, "expected", ()) or ())
        if token is None or token.type == "$END":
            span, what = _end_of_text(text, path), "end of file"
        elif token.type == "_NL":
            span, what = Span.point(path, token.line, token.column), "end of line"
        else:
            width = max(1, (token.end_column or token.column + 1) - token.column)
            span, what = Span.point(path, token.line, token.column, width), f"'{token.value}'"
        notes += _hints(token, expected)
    return Diagnostic(f"unexpected {what}, expected {_describe_expected(expected)}", span, tuple(notes))


def _hints(token: Token | None, expected: set[str]) -> list[Note]:
    """Notes for the mistakes people actually make."""
    kind = token.type if token is not None else "$END"
    if "ARROW" in expected and kind in ("COMPARE", "MINUS", "EQUAL"):
        return [Note("a bond is written 'bond tail -> head' ('->|' or '|->' to fix the causal stroke)")]
    if kind == "$END" and "END" in expected:
        return [Note("every 'model' needs a closing 'end'")]
    if kind == "EQUAL" and "NAME" in expected:
        return [Note("declare a value with 'param x = ...', a signal with 'signal x = ...'; "
                     "an element is written 'KIND name = value' or 'KIND name: relation'")]
    return []


def _blank_line(text: str, line: int) -> str:
    lines = text.split("\n")
    if 1 <= line <= len(lines):
        lines[line - 1] = " " * len(lines[line - 1])
    return "\n".join(lines)


def _parse_recovering(text: str, path: str, reporter: Reporter) -> Tree | None:
    """Parse; on a syntax error, report it, blank that line and try again, so all are found."""
    attempt = text
    seen: set[int] = set()
    for _ in range(MAX_SYNTAX_ERRORS):
        try:
            return parser().parse(attempt, start="start")
        except UnexpectedInput as error:
            line = getattr(error, "line", -1)
            token = getattr(error, "token", None)
            at_end = isinstance(error, UnexpectedEOF) or (token is not None and token.type == "$END")
            if line not in seen:
                reporter.diagnostics.append(_syntax_diagnostic(error, text, path))
            if at_end or line in seen or line < 1:
                return None
            seen.add(line)
            attempt = _blank_line(attempt, line)
    return None


# ---- tree to IR -----------------------------------------------------------------------------


class _E:
    """An expression under construction: its sympy value and the names it mentions."""

    __slots__ = ("value", "refs", "span")

    def __init__(self, value: sympy.Basic, refs: tuple[ir.Ref, ...] = ()):
        self.value = value
        self.refs = refs
        self.span: Span | None = None


def _spanned(method):
    """Give the ``_E`` an expression rule returns the span of that rule's text."""

    def wrapper(self, meta, children):
        result = method(self, meta, children)
        if result.span is None:
            result.span = self._span(meta)
        return result

    wrapper.__name__ = method.__name__
    return wrapper


_COMPARISONS = {"<": sympy.Lt, "<=": sympy.Le, ">": sympy.Gt, ">=": sympy.Ge,
                "==": sympy.Eq, "!=": sympy.Ne}


def _is_condition(value: sympy.Basic) -> bool:
    # sympy's Symbol is also a Boolean, so test for the condition-making classes themselves
    boolalg = sympy.logic.boolalg
    return isinstance(value, (boolalg.BooleanFunction, boolalg.BooleanAtom, sympy.core.relational.Relational))


@v_args(meta=True)
class _ToIR(Transformer):
    """Builds ``ir`` records from the parse tree; problems go to the reporter, never raised."""

    def __init__(self, path: str, reporter: Reporter):
        super().__init__()
        self.path = path
        self.reporter = reporter

    # -- positions --
    def _span(self, meta) -> Span:
        return Span(self.path, meta.line, meta.column, meta.end_line, meta.end_column)

    def _tspan(self, token: Token) -> Span:
        return Span(self.path, token.line, token.column, token.end_line, token.end_column)

    def _expr(self, e: _E, meta) -> ir.Expr:
        return ir.Expr(e.value, e.refs, e.span or self._span(meta))

    def _arith(self, meta, children, op, symbol_text: str) -> _E:
        left, right = children[0], children[-1]
        refs = left.refs + right.refs
        if _is_condition(left.value) or _is_condition(right.value):
            self.reporter.error(f"a condition cannot be used as a number in '{symbol_text}'", self._span(meta))
            return _E(sympy.Integer(0), refs)
        try:
            value = op(left.value, right.value)
        except (TypeError, ValueError, sympy.ShapeError, sympy.NonSquareMatrixError) as error:
            self.reporter.error(f"invalid operands for '{symbol_text}': {error}", self._span(meta))
            return _E(sympy.Integer(0), refs)
        if value.has(sympy.zoo, sympy.nan, sympy.oo):
            self.reporter.error("division by zero", self._span(meta))
        return _E(value, refs)

    # -- expressions --
    @_spanned
    def number(self, meta, children) -> _E:
        fraction = Fraction(str(children[0]))
        return _E(sympy.Rational(fraction.numerator, fraction.denominator))

    def ref(self, meta, children) -> ir.Ref:
        return ir.Ref(".".join(str(c) for c in children), self._span(meta))

    @_spanned
    def variable(self, meta, children) -> _E:
        ref: ir.Ref = children[0]
        if ref.name == "t":
            return _E(TIME_SYMBOL)
        if ref.name in CONSTANTS:
            return _E(CONSTANTS[ref.name])
        return _E(symbol(ref.name), (ref,))

    @_spanned
    def add(self, meta, c):
        return self._arith(meta, c, lambda a, b: a + b, "+")

    @_spanned
    def sub(self, meta, c):
        return self._arith(meta, c, lambda a, b: a - b, "-")

    @_spanned
    def mul(self, meta, c):
        return self._arith(meta, c, lambda a, b: a * b, "*")

    @_spanned
    def div(self, meta, c):
        def divide(a, b):
            if isinstance(b, sympy.MatrixBase):
                raise TypeError("cannot divide by a matrix")
            return a / b
        return self._arith(meta, c, divide, "/")

    @_spanned
    def pow(self, meta, c):
        return self._arith(meta, c, lambda a, b: a**b, "^")

    @_spanned
    def neg(self, meta, c):
        return self._arith(meta, [_E(sympy.Integer(0)), c[0]], lambda a, b: -b, "-")

    def pos(self, meta, c):
        return c[0]

    @_spanned
    def compare(self, meta, children) -> _E:
        left, op, right = children
        if isinstance(left.value, sympy.MatrixBase) or isinstance(right.value, sympy.MatrixBase):
            self.reporter.error("matrices cannot be compared", self._span(meta))
            return _E(sympy.true, left.refs + right.refs)
        return _E(_COMPARISONS[str(op)](left.value, right.value), left.refs + right.refs)

    def _logic(self, meta, children, op, word: str) -> _E:
        refs = tuple(r for c in children for r in c.refs)
        if not all(_is_condition(c.value) for c in children):
            self.reporter.error(f"'{word}' needs conditions (comparisons) on both sides", self._span(meta))
            return _E(sympy.true, refs)
        return _E(op(*(c.value for c in children)), refs)

    @_spanned
    def and_(self, meta, c):
        return self._logic(meta, c, sympy.And, "and")

    @_spanned
    def or_(self, meta, c):
        return self._logic(meta, c, sympy.Or, "or")

    @_spanned
    def not_(self, meta, c):
        return self._logic(meta, c, sympy.Not, "not")

    @_spanned
    def call(self, meta, children) -> _E:
        name_token, *args = children
        args = [a for a in args if a is not None]
        refs = tuple(r for a in args for r in a.refs)
        name = str(name_token)
        function = FUNCTIONS.get(name)
        if function is None:
            self.reporter.error(
                f"unknown function '{name}'", self._tspan(name_token),
                Note("known functions: " + ", ".join(sorted(FUNCTIONS))))
            return _E(sympy.Integer(0), refs)
        problem = self._arity_problem(function, len(args))
        if problem:
            self.reporter.error(f"'{name}' {problem}, got {len(args)}", self._span(meta))
            return _E(sympy.Integer(0), refs)
        try:
            return _E(function.build([a.value for a in args]), refs)
        except (TypeError, ValueError) as error:
            self.reporter.error(f"invalid arguments to '{name}': {error}", self._span(meta))
            return _E(sympy.Integer(0), refs)

    @staticmethod
    def _arity_problem(function, n: int) -> str:
        if function.max_args == function.min_args and n != n - 0 or (
                function.max_args == function.min_args and n != function.min_args):
            plural = "s" if function.min_args != 1 else ""
            return f"takes {function.min_args} argument{plural}"
        if n < function.min_args:
            return f"takes at least {function.min_args} arguments"
        if function.max_args is not None and n > function.max_args:
            return f"takes at most {function.max_args} arguments"
        if function.odd_arity and n % 2 == 0:
            return "takes condition/value pairs and a final default (an odd number of arguments)"
        return ""

    def row(self, meta, children):
        return children

    @_spanned
    def matrix(self, meta, rows) -> _E:
        refs = tuple(r for row in rows for e in row for r in e.refs)
        if len({len(row) for row in rows}) != 1:
            self.reporter.error("matrix rows have different lengths", self._span(meta))
            return _E(sympy.Integer(0), refs)
        return _E(sympy.ImmutableMatrix([[e.value for e in row] for row in rows]), refs)

    # -- small pieces --
    def _text(self, token: Token | None) -> str:
        return str(token)[1:-1] if token is not None else ""

    def _unit(self, token: Token | None) -> str | None:
        """The unit text inside ``[ ]``; reported if it does not parse or names an unknown unit."""
        if token is None:
            return None
        inner = str(token)[1:-1].strip()
        offset = str(token).index(inner[:1] or "]")
        try:
            tree = parser().parse(inner, start="unit")
        except UnexpectedInput as error:
            column = token.column + offset + max(getattr(error, "column", 1), 1) - 1
            self.reporter.error(f"cannot parse unit '[{inner}]'", Span.point(self.path, token.line, column),
                                Note("write units like [V], [N*m/s], [kg/m^3], [1/s], [-]"))
            return inner
        for name_token in tree.scan_values(lambda v: isinstance(v, Token) and v.type == "NAME"):
            name = str(name_token)
            if not is_known_unit(name) and name not in UNIT_FUNCTIONS:
                column = token.column + offset + name_token.column - 1
                self.reporter.error(f"unknown unit '{name}' in '[{inner}]'",
                                    Span.point(self.path, token.line, column, len(name)),
                                    Note("units are SI names with prefixes (mH, kg, uF), combined with * / ^"))
        return inner

    def _name(self, token: Token) -> str:
        name = str(token)
        if name in RESERVED_NAMES:
            self.reporter.error(f"'{name}' is reserved and cannot be declared", self._tspan(token))
        elif name.startswith("cse_") or name.startswith("_"):
            self.reporter.error(f"names starting with '{name.split('_')[0]}_' are reserved for generated code",
                                self._tspan(token))
        return name

    @staticmethod
    def _split(children, *kinds):
        """Pick the optional trailing tokens (UNIT, STRING) out of a statement's children."""
        found = {k: None for k in kinds}
        rest = []
        for c in children:
            if isinstance(c, Token) and c.type in found:
                found[c.type] = c
            else:
                rest.append(c)
        return rest, found

    # -- statements --
    def param(self, meta, children) -> ir.Parameter:
        (name, value), opt = self._split(children, "UNIT", "STRING")
        return ir.Parameter(self._name(name), self._expr(value, meta), self._unit(opt["UNIT"]),
                            self._text(opt["STRING"]), self._tspan(name))

    def input_decl(self, meta, children) -> ir.Input:
        (name, default), opt = self._split(children, "UNIT", "STRING")
        expr = self._expr(default, meta) if default is not None else None
        return ir.Input(self._name(name), expr, self._unit(opt["UNIT"]), self._text(opt["STRING"]),
                        self._tspan(name))

    def signal(self, meta, children) -> ir.Signal:
        (name, value), opt = self._split(children, "UNIT", "STRING")
        return ir.Signal(self._name(name), self._expr(value, meta), self._unit(opt["UNIT"]),
                         self._text(opt["STRING"]), self._tspan(name))

    def der(self, meta, children) -> ir.StateDecl:
        (name, value), opt = self._split(children, "UNIT", "STRING")
        return ir.StateDecl(self._name(name), self._expr(value, meta), self._unit(opt["UNIT"]),
                            self._text(opt["STRING"]), self._tspan(name))

    def init(self, meta, children) -> ir.Init:
        target, value = children
        return ir.Init(target, self._expr(value, meta), self._span(meta))

    def mode(self, meta, children) -> ir.Mode:
        name, value, description = children
        return ir.Mode(self._name(name), self._expr(value, meta), self._text(description), self._tspan(name))

    def port(self, meta, children) -> ir.PortDecl:
        name, target = children
        return ir.PortDecl(self._name(name), target, self._tspan(name))

    def output_item(self, meta, children) -> ir.Output:
        (name, value), opt = self._split(children, "UNIT", "STRING")
        return ir.Output(self._name(name), self._expr(value, meta), self._unit(opt["UNIT"]),
                         self._text(opt["STRING"]), self._tspan(name))

    def output(self, meta, children) -> list[ir.Output]:
        return children

    def kind(self, meta, children) -> Token:
        return children[0]

    def dimension(self, meta, children) -> tuple[str, int, Span]:
        return ("dimension", int(children[0]), self._span(meta))

    def ports(self, meta, children) -> tuple[str, int, Span]:
        return ("ports", int(children[0]), self._span(meta))

    def principal(self, meta, children) -> ir.Expr:
        return self._expr(children[0], meta)

    def relation(self, meta, children) -> ir.Relation:
        name, value = children
        return ir.Relation(str(name), self._expr(value, meta), self._tspan(name))

    def relations(self, meta, children) -> tuple[ir.Relation, ...]:
        return tuple(children)

    def element(self, meta, children) -> ir.ElementDecl:
        kind, dimension, ports, name, body = children
        for size in (dimension, ports):
            if size is not None and size[1] < 1:
                self.reporter.error(f"a {size[0]} must be at least 1", size[2])
        return ir.ElementDecl(
            kind=str(kind), kind_span=self._tspan(kind), name=self._name(name),
            dimension=dimension[1] if dimension else 1, ports=ports[1] if ports else 1,
            principal=body if isinstance(body, ir.Expr) else None,
            relations=body if isinstance(body, tuple) else (),
            span=self._span(meta), name_span=self._tspan(name))

    def endpoint(self, meta, children) -> ir.Endpoint:
        node, port = children
        return ir.Endpoint(str(node), str(port) if port is not None else None, self._span(meta))

    def bond(self, meta, children) -> ir.BondDecl:
        dimension, name, tail, arrow, head = children
        stroke = {"->": None, "->|": ir.Stroke.HEAD, "|->": ir.Stroke.TAIL}[str(arrow)]
        if dimension is not None and dimension[1] < 1:
            self.reporter.error("a dimension must be at least 1", dimension[2])
        return ir.BondDecl(self._name(name) if name is not None else None, tail, head, stroke,
                           dimension[1] if dimension else 1, self._span(meta))

    def set_mode(self, meta, children) -> ir.Action:
        target, value = children
        return ir.Action(target, self._expr(value, meta), False, self._span(meta))

    def reinit(self, meta, children) -> ir.Action:
        target, value = children
        return ir.Action(target, self._expr(value, meta), True, self._span(meta))

    def when(self, meta, children) -> ir.Event:
        trigger, condition, guard, *actions = children
        if _is_condition(condition.value):
            self.reporter.error(f"'{trigger}' takes an expression that crosses zero, not a condition",
                                self._span(meta))
        if guard is not None and not _is_condition(guard.value):
            self.reporter.error("the 'if' of a 'when' needs a condition", self._span(meta))
        return ir.Event(ir.Trigger(str(trigger)), self._expr(condition, meta),
                        self._expr(guard, meta) if guard is not None else None, tuple(actions),
                        self._span(meta))

    def import_stmt(self, meta, children) -> ir.Import:
        return ir.Import(self._text(children[0]), self._span(meta))

    def model(self, meta, children) -> ir.ModelDef:
        name, description, *statements = children
        flat: list = []
        for statement in statements:
            flat.extend(statement if isinstance(statement, list) else [statement])

        def pick(kind):
            return tuple(s for s in flat if isinstance(s, kind))

        return ir.ModelDef(
            name=self._name(name), description=self._text(description),
            parameters=pick(ir.Parameter), inputs=pick(ir.Input), elements=pick(ir.ElementDecl),
            bonds=pick(ir.BondDecl), signals=pick(ir.Signal), states=pick(ir.StateDecl),
            inits=pick(ir.Init), modes=pick(ir.Mode), events=pick(ir.Event), outputs=pick(ir.Output),
            ports=pick(ir.PortDecl), span=self._span(meta), name_span=self._tspan(name))

    def start(self, meta, children) -> ir.SourceFile:
        return ir.SourceFile(
            self.path,
            tuple(c for c in children if isinstance(c, ir.Import)),
            tuple(c for c in children if isinstance(c, ir.ModelDef)))


