"""Text to IR: parse a ``.bg`` file with the lark grammar and build ``ir.SourceFile``.

The grammar (``grammar/bondgraph.lark``) is the only source of syntax.  ``ToIR`` is a lark
``Transformer`` that turns the parse tree into the frozen records of ``bgc.ir`` and expressions
into sympy through the closed function table of ``bgc.expr`` -- no ``eval``, no ``sympify``.
Syntax errors are recovered from line by line so that one run reports all of them.
"""

from __future__ import annotations

import difflib
import itertools
import re
import unicodedata
from collections.abc import Iterator
from decimal import Decimal
from fractions import Fraction

import sympy
from lark import Token, Tree, v_args
from lark.exceptions import UnexpectedInput, VisitError
from lark.visitors import Transformer_NonRecursive
from sympy import S

from . import ir
from .diagnostics import Note, Reporter, Span
from .expr import (
    COMPARISONS,
    CONSTANTS,
    DOUBLE_EXPONENTS,
    FUNCTIONS,
    MAX_EXACT_EXPONENT,
    SYMPY_ERRORS,
    TIME_SYMBOL,
    arity_problem,
    constant_problem,
    constant_problem_in,
    is_condition,
    is_matrix,
    is_undefined,
    matrix_problem,
    symbol,
    too_large_power,
    what_is,
)
from .limits import MAX_FILE_BYTES, MAX_NESTING, MAX_STATEMENTS
from .syntax import _describe_expected, _parse_recovering, _SyntaxAnalysis, parser
from .units import UNIT_FUNCTIONS, suggest_unit, unit_problem

__all__ = ["parse", "parse_into", "parser", "RESERVED_NAMES"]

#: Names a user may not declare: the time, constants, and the prefix of generated temporaries.
RESERVED_NAMES = frozenset({"t", "pi", "der", "self"})
#: Largest multibond dimension or number of ports of a field.
_MAX_SIZE = 1000
#: What each reserved name is, for the message that forbids declaring it.
_RESERVED_WHY = {"t": "the time", "pi": "the constant 3.14159...", "der": "the derivative in 'der(x) = ...'",
                 "self": "kept for future use"}



def parse(text: str, path: str) -> ir.SourceFile:
    """Parse one file into its ``SourceFile``; raises ``BgcError`` with every problem found."""
    reporter = Reporter()
    source = parse_into(text, path, reporter)
    reporter.check()
    return source


def parse_into(text: str, path: str, reporter: Reporter) -> ir.SourceFile | None:
    """Parse one file, reporting problems to ``reporter``; None if the file has syntax errors.

    Errors found after the syntax (an unknown function, a bad unit, a reserved name) leave a
    complete ``SourceFile`` with a neutral placeholder where the problem was, so that later
    checks can still run and report their own, independent errors.
    """
    before = len(reporter.diagnostics)
    if not _within_size(text, path, reporter):
        return None
    tree = _parse_recovering(text, path, reporter)
    if tree is None or len(reporter.diagnostics) > before:
        return None
    deep = _too_deep(tree)
    if deep is not None:  # sympy would recurse as deep: refuse before building anything
        reporter.error(f"expression nested too deeply: more than {MAX_NESTING} levels",
                       Span.point(path, deep.meta.line, deep.meta.column))
        return None
    try:
        return _ToIR(path, reporter).transform(tree)
    except VisitError as error:  # a bug in the transformer must not pass as a user error
        raise error.orig_exc from error


# ---- tree to IR -----------------------------------------------------------------------------


class _E:
    """An expression under construction: its sympy value and the names it mentions.

    ``failed`` marks a part already reported as wrong; its value is a placeholder, and the
    expressions around it are not checked again, so one mistake gives one message.

    A sum ``a + b - c + ...`` (a product ``a * b / c ...``) is collected term by term and built
    into one sympy ``Add`` (``Mul``) when its value is first read: sympy would rebuild the whole
    sum at each operator, a cost quadratic in the length of the expression.
    """

    __slots__ = ("_value", "_refs", "span", "failed", "_terms", "_chain")

    def __init__(self, value: sympy.Basic | None, refs: tuple[ir.Ref, ...] | list[ir.Ref] = (),
                 failed: bool = False):
        self._value = value
        self._refs = refs
        self.span: Span | None = None
        self.failed = failed
        self._terms: list[sympy.Basic] | None = None  # a sum or product still being collected
        self._chain = ""  # "+" or "*": which

    @property
    def value(self) -> sympy.Basic:
        if self._terms is not None:
            self._value = (sympy.Add if self._chain == "+" else sympy.Mul)(*self._terms)
            self._terms = None
        return self._value

    @property
    def refs(self) -> tuple[ir.Ref, ...]:
        if isinstance(self._refs, list):
            self._refs = tuple(self._refs)
        return self._refs

    def is_number_chain(self) -> bool:
        """Whether this is a sum or product still collected (so a number, not a condition or matrix)."""
        return self._terms is not None


def _failed(refs: tuple[ir.Ref, ...] = ()) -> _E:
    """The placeholder for a reported error; it keeps the names, so they are still checked."""
    return _E(sympy.Integer(0), refs, failed=True)


def _refs(parts) -> tuple[ir.Ref, ...]:
    return tuple(r for part in parts for r in part.refs)


def _spanned(method):
    """Give the ``_E`` an expression rule returns the span of that rule's text."""

    def wrapper(self, meta, children):
        result = method(self, meta, children)
        if result.span is None:
            result.span = self._span(meta)
        return result

    wrapper.__name__ = method.__name__
    return wrapper


@v_args(meta=True)
class _ToIR(Transformer_NonRecursive):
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
        """The ``ir.Expr`` of a finished expression; a constant in it that generated code could not
        hold (complex, infinite, beyond the doubles) is reported at the expression."""
        span = e.span or self._span(meta)
        problem = "" if e.failed else constant_problem_in(e.value)
        if problem:
            self.reporter.error(problem, span)
            return ir.Expr(sympy.Integer(0), e.refs, span)
        return ir.Expr(e.value, e.refs, span)

    def _value(self, e: _E, meta, what: str, matrix: bool = False) -> ir.Expr:
        """The ``ir.Expr`` of a statement's value, which must be a number (or a matrix if allowed)."""
        kind = None if e.failed else what_is(e.value)
        if kind is not None and not (matrix and kind == "a matrix"):
            self.reporter.error(f"{what} must be a number, not {kind}", e.span or self._span(meta))
            return ir.Expr(sympy.Integer(0), e.refs, e.span or self._span(meta))
        return self._expr(e, meta)

    def _arith(self, meta, children, op, symbol_text: str) -> _E:
        left, right = children[0], children[-1]
        if left.failed or right.failed:
            return _failed(left.refs + right.refs)
        if symbol_text in "+-*/" and _chainable(left) and _chainable(right) and not (_number(left) and _number(right)):
            return self._chained(meta, left, right, symbol_text)
        refs = left.refs + right.refs
        if is_condition(left.value) or is_condition(right.value):
            self.reporter.error(f"a condition cannot be used as a number in '{symbol_text}'", self._span(meta))
            return _failed(refs)
        problem = matrix_problem(symbol_text, left.value, right.value)
        if problem is None and symbol_text == "^" and too_large_power(left.value, right.value):
            problem = f"the exponent is too large (more than {MAX_EXACT_EXPONENT})"
        if problem is None:
            try:
                value = op(left.value, right.value)
            except SYMPY_ERRORS:
                problem = f"cannot compute '{symbol_text}' of these operands"
        if problem is not None:
            self.reporter.error(problem, self._span(meta))
            return _failed(refs)
        if is_undefined(value):
            self.reporter.error("division by zero", self._span(meta))
            return _failed(refs)
        return self._constant_checked(_E(value, refs), meta, (left, right))

    def _chained(self, meta, left: _E, right: _E, symbol_text: str) -> _E:
        """``left op right`` for + - * / of two numbers (not conditions, not matrices): the term joins
        the sum or product ``left`` collects, or starts one."""
        chain = "+" if symbol_text in "+-" else "*"
        term = right.value
        if symbol_text == "/":
            if term.is_zero:
                self.reporter.error("division by zero", self._span(meta))
                return _failed(left.refs + right.refs)
            term = sympy.Pow(term, S.NegativeOne)
        elif symbol_text == "-":
            term = -term
        if left.is_number_chain() and left._chain == chain:
            terms, refs = left._terms, left._refs  # left is read by nothing else: extend its lists
            if not isinstance(refs, list):
                refs = list(refs)
        else:
            terms, refs = [left.value], list(left.refs)
        terms.append(term)
        refs.extend(right.refs)
        result = _E(None, refs)
        result._terms, result._chain = terms, chain
        return result

    def _constant_checked(self, result: _E, meta, parts) -> _E:
        """``result``, or a reported error if it is a constant of constant ``parts`` that generated
        code cannot hold (the value of ``sqrt(-1)``, ``1e300 * 1e300``, ``exp(1000)``)."""
        if not all(p.value.is_number for p in parts) or not result.value.is_number:
            return result
        problem = constant_problem(result.value)
        if problem:
            self.reporter.error(problem, self._span(meta))
            return _failed(result.refs)
        return result

    # -- expressions --
    @_spanned
    def number(self, meta, children) -> _E:
        text = str(children[0])
        number = Decimal(text)
        if number and number.adjusted() not in DOUBLE_EXPONENTS:
            self.reporter.error(f"the number {text} is out of the range of double precision "
                                f"(about 1e-308 to 1e308)", self._span(meta))
            return _failed()
        fraction = Fraction(number)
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
        return self._arith(meta, c, lambda a, b: a / b, "/")

    @_spanned
    def pow(self, meta, c):
        return self._arith(meta, [c[0], c[-1]], lambda a, b: a**b, "^")

    @_spanned
    def neg(self, meta, c):
        operand = c[0]
        if operand.failed:
            return _failed(operand.refs)
        if is_condition(operand.value):
            self.reporter.error("a condition cannot be used as a number in '-'", self._span(meta))
            return _failed(operand.refs)
        return _E(-operand.value, operand.refs)

    def pos(self, meta, c):
        return c[0]

    @_spanned
    def compare(self, meta, children) -> _E:
        left, op, right = children
        refs = left.refs + right.refs
        if left.failed or right.failed:
            return _failed(refs)
        for side in (left, right):
            kind = what_is(side.value)
            if kind is not None:
                self.reporter.error(f"{kind} cannot be compared with '{op}'", side.span or self._span(meta))
                return _failed(refs)
        try:
            return _E(COMPARISONS[str(op)](left.value, right.value), refs)
        except SYMPY_ERRORS:
            self.reporter.error(f"cannot compare these values with '{op}': they are not real numbers",
                                self._span(meta))
            return _failed(refs)

    def _logic(self, meta, children, op, word: str) -> _E:
        refs = _refs(children)
        if any(c.failed for c in children):
            return _failed(refs)
        wrong = next((c for c in children if not is_condition(c.value)), None)
        if wrong is not None:
            needs = ("conditions (comparisons such as 'x > 0') on both sides" if len(children) == 2 else
                     "a condition (a comparison such as 'x > 0') after it")
            self.reporter.error(f"'{word}' needs {needs}, not {what_is(wrong.value) or 'a number'}",
                                wrong.span or self._span(meta))
            return _failed(refs)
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
        refs = _refs(args)
        name = str(name_token)
        function = FUNCTIONS.get(name)
        if function is None:
            self.reporter.error(
                f"unknown function '{name}'", self._tspan(name_token),
                *_did_you_mean(name, FUNCTIONS), Note("known functions: " + ", ".join(sorted(FUNCTIONS))))
            return _failed(refs)
        if any(a.failed for a in args):
            return _failed(refs)
        problem = arity_problem(function, len(args))
        if problem:
            self.reporter.error(f"'{name}' {problem}, got {len(args)}", self._span(meta))
            return _failed(refs)
        if not self._arguments_ok(name, function, args):
            return _failed(refs)
        problem = function.problem([a.value for a in args])
        if problem:
            self.reporter.error(f"'{name}' {problem}", self._span(meta))
            return _failed(refs)
        try:
            value = function.build([a.value for a in args])
        except SYMPY_ERRORS:
            value = sympy.nan
        if is_undefined(value):
            self.reporter.error(f"'{name}' is not defined for these arguments", self._span(meta))
            return _failed(refs)
        return self._constant_checked(_E(value, refs), meta, args)

    def _arguments_ok(self, name: str, function, args: list[_E]) -> bool:
        """Numbers everywhere, except the conditions of ``piecewise``; reports the first misfit."""
        for index, arg in enumerate(args):
            wants_condition = function.odd_arity and index % 2 == 0 and index < len(args) - 1
            kind = what_is(arg.value)
            if wants_condition and not is_condition(arg.value):
                problem = "must be a condition, such as 'x > 0'"
            elif not wants_condition and kind is not None:
                problem = f"must be a number, not {kind}"
            else:
                continue
            self.reporter.error(f"argument {index + 1} of '{name}' {problem}", arg.span)
            return False
        return True

    def row(self, meta, children):
        return children

    @_spanned
    def matrix(self, meta, rows) -> _E:
        refs = tuple(r for row in rows for e in row for r in e.refs)
        if any(e.failed for row in rows for e in row):
            return _failed(refs)
        if len({len(row) for row in rows}) != 1:
            self.reporter.error("matrix rows have different lengths", self._span(meta))
            return _failed(refs)
        for entry in (e for row in rows for e in row):
            kind = what_is(entry.value)
            if kind is not None:
                self.reporter.error(f"a matrix entry must be a number, not {kind}", entry.span)
                return _failed(refs)
        return _E(sympy.ImmutableMatrix([[e.value for e in row] for row in rows]), refs)


    # -- small pieces --
    def _text(self, token: Token | None) -> str:
        """A description's text; a control character in it is reported (it would reach C, Python and XML)."""
        if token is None:
            return ""
        text = str(token)[1:-1]
        bad = next((i for i, ch in enumerate(text) if not _plain_text(ch)), None)
        if bad is not None:
            self.reporter.error(f"control character U+{ord(text[bad]):04X} in a description",
                                Span.point(self.path, token.line, token.column + 1 + bad),
                                Note("a description is copied into the generated code and the FMU's XML: "
                                     "write it as plain text"))
        return text

    def _unit(self, token: Token | None) -> str | None:
        """The unit text inside ``[ ]``; reported if it does not parse or names an unknown unit."""
        if token is None:
            return None
        inner = str(token)[1:-1].strip()
        if not inner:
            self.reporter.error("empty unit '[]'", self._tspan(token), Note("write [-] for a dimensionless value"))
            return None
        offset = token.column + str(token).index(inner[0])  # the column of the unit text
        try:
            tree = parser().parse(inner, start="unit")
        except UnexpectedInput as error:
            analysis = _SyntaxAnalysis(error, inner, self.path, start="unit")
            where, what = analysis.position, "end of the unit" if analysis.at_end else analysis.found_text()
            expected = _describe_expected(analysis.expected, end_word="']'")
            self.reporter.error(f"cannot parse unit '[{inner}]': unexpected {what}, expected {expected}",
                                Span.point(self.path, token.line, offset + where),
                                Note("write units like [V], [N*m/s], [kg/m^3], [1/s], [-]"))
            return inner
        for name_token, is_function in _unit_names(tree):
            name = str(name_token)
            problem = unit_problem(name) if not is_function else None
            if problem is not None and not problem.startswith("unknown"):
                self.reporter.error(f"cannot use '{name}' in unit '[{inner}]': {problem}",
                                    Span.point(self.path, token.line, offset + name_token.column - 1, len(name)))
                continue
            known = name in UNIT_FUNCTIONS if is_function else problem is None
            if not known:
                what = "function" if is_function else "unit"
                hint = ("the only function in units is sqrt" if is_function else
                        "units are SI names with prefixes (mH, kg, uF) and customary "
                        "ones (rpm, degC, bar, percent), combined with * / ^")
                guess = _did_you_mean(name, UNIT_FUNCTIONS) if is_function else (
                    (Note(f"did you mean '{suggest_unit(name)}'?"),) if suggest_unit(name) else ())
                self.reporter.error(f"unknown {what} '{name}' in unit '[{inner}]'",
                                    Span.point(self.path, token.line, offset + name_token.column - 1, len(name)),
                                    *guess, Note(hint))
        return inner

    def _name(self, token: Token) -> str:
        name = str(token)
        if name in RESERVED_NAMES:
            self.reporter.error(f"'{name}' is reserved and cannot be declared", self._tspan(token),
                                Note(f"'{name}' is {_RESERVED_WHY[name]}"))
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
        return ir.Parameter(self._name(name), self._value(value, meta, f"the value of parameter '{name}'"),
                            self._unit(opt["UNIT"]), self._text(opt["STRING"]), self._tspan(name))

    def input_decl(self, meta, children) -> ir.Input:
        (name, *default), opt = self._split(children, "UNIT", "STRING")
        expr = self._value(default[0], meta, f"the default of input '{name}'") if default else None
        return ir.Input(self._name(name), expr, self._unit(opt["UNIT"]), self._text(opt["STRING"]),
                        self._tspan(name))

    def signal(self, meta, children) -> ir.Signal:
        (name, value), opt = self._split(children, "UNIT", "STRING")
        return ir.Signal(self._name(name), self._value(value, meta, f"signal '{name}'"), self._unit(opt["UNIT"]),
                         self._text(opt["STRING"]), self._tspan(name))

    def der(self, meta, children) -> ir.StateDecl:
        (name, value), opt = self._split(children, "UNIT", "STRING")
        return ir.StateDecl(self._name(name), self._value(value, meta, f"der({name})"), self._unit(opt["UNIT"]),
                            self._text(opt["STRING"]), self._tspan(name))

    def init(self, meta, children) -> ir.Init:
        target, value = children
        return ir.Init(target, self._value(value, meta, f"the initial value of '{target.name}'"), self._span(meta))

    def mode(self, meta, children) -> ir.Mode:
        name, value, description = children
        return ir.Mode(self._name(name), self._value(value, meta, f"the initial value of mode '{name}'"),
                       self._text(description), self._tspan(name))

    def port(self, meta, children) -> ir.PortDecl:
        name, target = children
        return ir.PortDecl(self._name(name), target, self._tspan(name))

    def output_item(self, meta, children) -> ir.Output:
        (name, value), opt = self._split(children, "UNIT", "STRING")
        return ir.Output(self._name(name), self._value(value, meta, f"output '{name}'"), self._unit(opt["UNIT"]),
                         self._text(opt["STRING"]), self._tspan(name))

    def output(self, meta, children) -> list[ir.Output]:
        return children

    def _size(self, size: tuple[str, int, Span] | None) -> int:
        """A multibond dimension or a number of ports; below 1 is reported and read as 1."""
        if size is None:
            return 1
        what, value, span = size
        if value < 1:
            self.reporter.error(f"the {what} must be at least 1", span)
            return 1
        if value > _MAX_SIZE:
            self.reporter.error(f"the {what} {value} is too large (at most {_MAX_SIZE})", span)
            return 1
        return value

    def kind(self, meta, children) -> Token:
        return children[0]

    def dimension(self, meta, children) -> tuple[str, int, Span]:
        return ("dimension", int(children[0]), self._span(meta))

    def ports(self, meta, children) -> tuple[str, int, Span]:
        return ("number of ports", int(children[0]), self._span(meta))

    def principal(self, meta, children) -> ir.Expr:
        return self._value(children[0], meta, "the value of an element", matrix=True)

    def relation(self, meta, children) -> ir.Relation:
        name, value = children
        return ir.Relation(str(name), self._value(value, meta, f"'{name}'", matrix=True), self._tspan(name))

    def relations(self, meta, children) -> tuple[ir.Relation, ...]:
        return tuple(children)

    def element(self, meta, children) -> ir.ElementDecl:
        kind, dimension, ports, name, body = children
        return ir.ElementDecl(
            kind=str(kind), kind_span=self._tspan(kind), name=self._name(name),
            dimension=self._size(dimension), ports=self._size(ports),
            principal=body if isinstance(body, ir.Expr) else None,
            relations=body if isinstance(body, tuple) else (),
            span=self._span(meta), name_span=self._tspan(name))

    def endpoint(self, meta, children) -> ir.Endpoint:
        node, port = children
        return ir.Endpoint(str(node), str(port) if port is not None else None, self._span(meta))

    def bond(self, meta, children) -> ir.BondDecl:
        dimension, name, tail, arrow, head = children
        stroke = {"->": None, "->|": ir.Stroke.HEAD, "|->": ir.Stroke.TAIL}[str(arrow)]
        return ir.BondDecl(self._name(name) if name is not None else None, tail, head, stroke,
                           self._size(dimension), self._span(meta))

    def set_mode(self, meta, children) -> ir.Action:
        target, value = children
        return ir.Action(target, self._value(value, meta, f"the new value of '{target.name}'"), False,
                         self._span(meta))

    def reinit(self, meta, children) -> ir.Action:
        target, value = children
        return ir.Action(target, self._value(value, meta, f"the new value of '{target.name}'"), True,
                         self._span(meta))

    def when(self, meta, children) -> ir.Event:
        trigger, condition, guard, *actions = children
        if is_condition(condition.value) and not condition.failed:
            self.reporter.error(f"'{trigger}' takes an expression that crosses zero, not a condition",
                                condition.span or self._span(meta),
                                Note(f"write the difference: 'when {trigger}(x - 1)' for the moment x passes 1"))
            condition = _failed(condition.refs)
        expr = self._value(condition, meta, f"the expression of '{trigger}'")
        if guard is not None and not guard.failed and not is_condition(guard.value):
            self.reporter.error("the 'if' of a 'when' needs a condition, such as 'b == 0'",
                                guard.span or self._span(meta))
        return ir.Event(ir.Trigger(str(trigger)), expr,
                        self._expr(guard, meta) if guard is not None else None, tuple(actions),
                        self._span(meta))

    def import_stmt(self, meta, children) -> ir.Import:
        return ir.Import(self._text(children[0]), self._tspan(children[0]))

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


def _chainable(e: _E) -> bool:
    """Whether ``e`` may join a sum or product being collected: a number, not a condition or matrix."""
    return e.is_number_chain() or not (is_condition(e.value) or is_matrix(e.value))


def _number(e: _E) -> bool:
    """Whether ``e`` is a plain number (computed at once, so that its range is checked where it is made)."""
    return not e.is_number_chain() and e.value.is_Number


def _plain_text(ch: str) -> bool:
    """Not a control character (a tab is allowed) and a character XML 1.0 can hold."""
    return ch == "\t" or (unicodedata.category(ch) != "Cc" and ch not in "\ufffe\uffff")


def _within_size(text: str, path: str, reporter: Reporter) -> bool:
    """At most MAX_FILE_BYTES characters and MAX_STATEMENTS statements (lines and ';'), found before parsing."""
    if len(text) > MAX_FILE_BYTES:
        reporter.error(f"the text is too large: {len(text):,} characters, more than {MAX_FILE_BYTES:,}",
                       Span.point(path, 1, 1))
        return False
    if text.count("\n") + text.count(";") <= MAX_STATEMENTS:
        return True
    separator = next(itertools.islice(re.finditer(r"[\n;]", text), MAX_STATEMENTS, None))  # the first one too many
    line = text.count("\n", 0, separator.start()) + 1
    column = separator.start() - text.rfind("\n", 0, separator.start())
    reporter.error(f"too many statements: more than {MAX_STATEMENTS:,} lines and ';' in one file",
                   Span.point(path, line, column))
    return False


def _too_deep(tree: Tree) -> Tree | None:
    """The first expression of ``tree`` nested deeper than MAX_NESTING, or None; iterative, at any depth.

    Each operator and call is a level, except in a chain sympy keeps flat (``a + b - c``,
    ``a * b / c``, ``x and y and z``, ``- - x``: one level); statements and leaves are none."""
    stack = [(tree, 0)]
    while stack:
        node, depth = stack.pop()
        family = _FLAT_FAMILIES.get(node.data)
        for child in node.children:
            if not isinstance(child, Tree):
                continue
            level = depth
            if child.data in _NESTING and not (family is not None and _FLAT_FAMILIES.get(child.data) == family):
                level += 1
                if level > MAX_NESTING:
                    return child
            stack.append((child, level))
    return None


_FLAT_FAMILIES = {"add": "sum", "sub": "sum", "mul": "product", "div": "product", "and_": "and", "or_": "or",
                  "neg": "sign", "pos": "sign", "not_": "not"}
#: The parse-tree nodes that nest an expression one level deeper.
_NESTING = frozenset({"add", "sub", "mul", "div", "pow", "neg", "pos", "call", "compare", "and_", "or_", "not_",
                      "matrix", "row"})


def _unit_names(tree: Tree) -> Iterator[tuple[Token, bool]]:
    """Every name in a parsed unit, and whether it is applied as a function (``sqrt(Hz)``)."""
    for factor in tree.iter_subtrees_topdown():
        children = factor.children
        if factor.data == "unit_factor" and isinstance(children[0], Token) and children[0].type == "NAME":
            yield children[0], len(children) > 1 and isinstance(children[1], Tree)


def _did_you_mean(name: str, candidates) -> tuple[Note, ...]:
    close = difflib.get_close_matches(name, sorted(candidates), n=1, cutoff=0.6)
    return (Note(f"did you mean '{close[0]}'?"),) if close else ()

