"""Property test through the back ends: a model bgc accepts gives code that builds, imports and runs.

Hypothesis draws two kinds of model: models assembled from well-formed statements (a source and
storage, resistive and two-port elements on a junction, with parameters, signals and outputs) whose
constants reach the ends of double precision and beyond, whose descriptions and units carry quotes,
backslashes, comment ends, format directives and control characters, and whose names are those of
the generated code's own symbols (``x0``, ``rhs``, ``I``, ``fmi2Component``, C and Python keywords);
and the chapter models of ``models/`` with a few mutations (a number replaced by an extreme, a
right-hand side wrapped in a function or scaled, a description replaced, a line deleted, an element
added).  Each goes through what ``bgc check`` and ``bgc compile --target all --main`` do, and the
property is: either a ``BgcError`` whose diagnostics are located in the file and render, or

- the C (model and driver) compiles with ``-std=c99 -Wall -Wextra -Werror``,
- the Python module imports, and ``rhs`` and ``outputs`` run at ``x0`` (a NaN is allowed; an
  exception other than the generated code's documented ones, a singular linear system or a Newton
  iteration that did not converge, is not),
- the FMU builds and passes FMPy's validation (``bgc.fmi.fmu_archive`` validates every archive).

``make test`` runs a bounded, derandomized number of examples; ``make fuzz`` (``BGC_FUZZ_EXAMPLES``)
a campaign with the example database under ``build/``.  A failure found is fixed in bgc and kept,
minimised, as an error golden in ``tests/errors/`` (``dependent_storage_chain``) or as a test of
the stage it was in.
"""

from __future__ import annotations

import difflib
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
from fuzz_strategies import check_located, fuzz_settings
from hypothesis import given
from hypothesis import strategies as st

from bgc.build import load_python_module
from bgc.codegen import compile_system, write_files
from bgc.diagnostics import BgcError, render_all
from bgc.fmi import fmu_archive
from bgc.pipeline import assign, checked_model, compile_file

ROOT = Path(__file__).resolve().parent.parent
CHAPTER = {p.stem: p.read_text(encoding="utf-8") for p in sorted((ROOT / "models").glob("*.bg"))}
C_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror")
#: The exceptions the generated Python documents (``bgc.contract.Status``), with their words.
RUNTIME_FAILURES = ((np.linalg.LinAlgError, "singular linear system at t = "),
                    (ArithmeticError, "Newton iteration did not converge at t = "))

# ---- the pieces of a model ------------------------------------------------------------------

#: Names of the generated code's own symbols, of C and Python keywords and library functions, of FMI.
NAMES = ["k", "x0", "rhs", "I", "E", "C", "R", "x", "p", "u", "y", "y0", "modes", "out", "status", "fmi2Component",
         "fmi2Real", "fmi2OK", "fmi2Functions", "double", "int", "return", "static", "const", "signed", "lambda",
         "None", "True", "self", "np", "numpy", "math", "inf", "nan", "NAN", "INFINITY", "HUGE_VAL", "NULL",
         "M_PI", "errno", "exp", "sqrt", "abs", "Abs", "main", "printf", "sizes", "constants", "default_parameters"]
#: Constants: ordinary ones, those at the ends of double precision, and those beyond (or not real).
CONSTANTS = ["0", "1", "2.5", "0.1", "-3", "1e-3", "1e15", "(1 / 3)", "pi"]
EDGES = ["1e308", "1.7976931348623157e308", "2.2250738585072014e-308", "5e-324", "1e-320", "9007199254740993",
         "123456789012345678901234567890", "(2^1023)", "(10^308)", "(2^-1074)", "exp(709)", "-0.0"]
BEYOND = ["1.8e308", "2e-324", "1e400", "1e-400", "(2^1024)", "(10^-400)", "(1e300 * 1e300)", "(-8)^(1/3)",
          "sqrt(-1)", "log(0)", "exp(710)", "(0 / 0)", "(1 / 0)"]
#: Pieces of descriptions: plain, then quotes, escapes, comment ends, template and format syntax, line
#: and paragraph separators, control characters.
PLAIN = ["plain", "a 'quoted' word", "back\\slash", "\\n", "\\x00", "\\", "*/", "/*", "??/", "//", "#", "%s",
         "%n", "{{ x }}", "{% if %}", "]]>", "<b>", "&amp;", "&", "'''", "µ", "\U0001f600", "é", "$x", "`cmd`",
         "\u00a0"]
HOSTILE = ["\t", "\x00", "\x1b[31m", "\x7f", "\x0c", "\r", "\u2028", "\u0085", "\ufeff", "\u202e"]
UNITS = ["", "", "", " [V]", " [Ohm]", " [m/s]", " [-]", " [1/s]", " [kg*m^2]", " [N*m*s]"]
ODD_UNITS = [" [%]", " [µm]", " [foo]", " [m^1e400]", " [1/0]"]
UNARY = ["sin", "cos", "exp", "log", "sqrt", "abs", "sign", "tanh", "atan", "asin", "acos", "sinh", "cosh", "tan"]
BINARY = ["min", "max", "atan2"]
OPERATORS = ["+", "-", "*", "/"]


def _texts(hostile: bool):
    """Text every target must print as it is; in a hostile model sometimes characters bgc refuses."""
    return st.lists(st.sampled_from(PLAIN + HOSTILE if hostile else PLAIN), max_size=4).map("".join)


def _constants(hostile: bool):
    """Ordinary constants and ones at the ends of double precision; in a hostile model also beyond."""
    ordinary = st.sampled_from(CONSTANTS)
    return st.one_of(ordinary, ordinary, st.sampled_from(EDGES + BEYOND if hostile else EDGES))


def _units(hostile: bool):
    return st.sampled_from(UNITS + ODD_UNITS if hostile else UNITS)


def _expression(leaves, hostile: bool):
    """Well-formed arithmetic over ``leaves``: the functions with their arities, the operators, powers
    (in a hostile model of any two expressions, else squares and square roots)."""
    def extend(inner):
        power = (st.tuples(inner, inner).map(lambda b: f"({b[0]} ^ {b[1]})") if hostile
                 else st.tuples(inner, st.sampled_from(["2", "-1", "0.5", "3"])).map(lambda b: f"({b[0]} ^ {b[1]})"))
        return st.one_of(
            st.tuples(inner, st.sampled_from(OPERATORS), inner).map(lambda b: f"({b[0]} {b[1]} {b[2]})"),
            st.tuples(st.sampled_from(UNARY), inner).map(lambda c: f"{c[0]}({c[1]})"),
            st.tuples(st.sampled_from(BINARY), inner, inner).map(lambda c: f"{c[0]}({c[1]}, {c[2]})"),
            inner.map(lambda e: f"-{e}"),
            power,
        )

    return st.recursive(leaves, extend, max_leaves=5)


@st.composite
def assembled_models(draw) -> str:
    """A source, a junction and one to four elements on it, parameters, an input, a mode switched by an
    event, and outputs; one model in three is hostile (constants beyond double precision, control
    characters)."""
    hostile = draw(st.sampled_from([False, False, True]))
    names = draw(st.lists(st.sampled_from(NAMES), min_size=10, max_size=10, unique=True))
    model, params, (src, junction), elements, (drive, mode) = names[0], names[1:4], names[4:6], names[6:8], names[8:]
    constant = _constants(hostile)
    value = _expression(st.one_of(constant, st.sampled_from(params)), hostile)
    lines = [f'model {model} "{draw(_texts(hostile))}"']
    for name in params:
        lines.append(f'  param {name} = {draw(constant)}{draw(_units(hostile))} "{draw(_texts(hostile))}"')
    extras = draw(st.sets(st.sampled_from(["input", "mode"])))
    if "input" in extras:
        lines.append(f'  input {drive} = {draw(constant)}{draw(_units(hostile))} "{draw(_texts(hostile))}"')
        value = _expression(st.one_of(constant, st.sampled_from(params), st.just(drive)), hostile)
    if "mode" in extras:
        lines.append(f'  mode {mode} = 0 "{draw(_texts(hostile))}"')
    modulated = value if "mode" not in extras else st.tuples(value, value).map(
        lambda v: f"piecewise({mode} == 0, {v[0]}, {v[1]})")  # what a modulated source or a relation may use
    lines.append(f"  {draw(st.sampled_from(['Se', 'Sf']))} {src} = {draw(value)}")
    lines.append(f"  {draw(st.sampled_from(['0', '1']))} {junction}")
    lines.append(f"  bond {src} -> {junction}")
    kinds = draw(st.lists(st.sampled_from(["C", "I", "R", "C:", "R:", "MSe"]), min_size=1, max_size=len(elements)))
    ports = []
    for kind, name in zip(kinds, elements, strict=False):
        port = "q" if kind.startswith("C") else "p" if kind == "I" else "f"
        relation = _expression(st.one_of(st.just(port), constant, st.sampled_from(params)), hostile)
        if kind == "R:":
            lines.append(f"  R {name}: e = {draw(relation)} * {draw(modulated)}")
        elif kind == "C:":
            lines.append(f"  C {name}: e = {draw(relation)}")
        elif kind == "MSe":
            lines.append(f"  MSe {name}: e = {draw(modulated)} * step(t - 1)")
        else:
            lines.append(f"  {kind} {name} = {draw(value)}")
        lines.append(f"  bond {junction} -> {name}")
        ports.append(f"{name}.{'e' if kind == 'MSe' else port}")
    outputs = st.sampled_from(ports).flatmap(lambda p: _expression(st.one_of(st.just(p), constant), hostile))
    if "mode" in extras:
        lines.append(f"  when rising({draw(outputs)} - {draw(constant)}): {mode} = 1")
    for i in range(draw(st.integers(0, 2))):
        lines.append(f'  output {draw(st.sampled_from(NAMES))}_{i} = {draw(outputs)}{draw(_units(hostile))} '
                     f'"{draw(_texts(hostile))}"')
    lines.append("end")
    return "\n".join(lines) + "\n"


_NUMBER = re.compile(r"(?<![\w.])\d+(\.\d*)?([eE][-+]?\d+)?(?![\w.])")
_DESCRIPTION = re.compile(r'"[^"\n]*"')
_RIGHT_HAND = re.compile(r"^(\s*(?:param|signal|output|[A-Z][A-Za-z]*)\s.*?=\s*)([^#\n]+?)(\s*(?:\[[^\]]*\])?\s*"
                         r'(?:"[^"]*")?\s*(?:#.*)?)$', re.M)
_JUNCTION = re.compile(r"^\s*[01]\s+(\w+)\s*(?:#.*)?$", re.M)


class Mutant:
    """A chapter model with mutations; shown as the diff from the original (a failing example's report)."""

    def __init__(self, name: str, text: str):
        self.name, self.text = name, text

    def diff(self) -> str:
        return "".join(difflib.unified_diff(CHAPTER[self.name].splitlines(True), self.text.splitlines(True),
                                            f"models/{self.name}.bg", "mutated"))

    def __repr__(self) -> str:
        return f"Mutant({self.name!r}, diff:\n{self.diff()})"

    def _repr_pretty_(self, printer, cycle) -> None:  # how hypothesis shows a failing example
        printer.text(repr(self))


@st.composite
def mutated_chapter_models(draw) -> Mutant:
    """A chapter model with one to three mutations (hostile ones in one model of three)."""
    name = draw(st.sampled_from(sorted(CHAPTER)))
    text, hostile = CHAPTER[name], draw(st.sampled_from([False, False, True]))
    for _ in range(draw(st.integers(1, 3))):
        text = _mutate(draw, text, hostile)
    return Mutant(name, text)


def _mutate(draw, text: str, hostile: bool) -> str:
    how = draw(st.sampled_from(["number", "number", "right hand", "description", "delete line", "add element"]))
    pattern = {"number": _NUMBER, "right hand": _RIGHT_HAND, "description": _DESCRIPTION}.get(how)
    if pattern is not None:
        spots = list(pattern.finditer(text))
        if not spots:
            return text
        spot = spots[draw(st.integers(0, len(spots) - 1))]
        if how == "number":
            new = draw(_constants(hostile))
        elif how == "description":
            new = f'"{draw(_texts(hostile))}"'
        else:
            wrapped = draw(st.sampled_from(["({}) * {}", "{f}({})", "({}) + {}", "({}) / {}", "({}) ^ {}"]))
            new = spot.group(1) + wrapped.format(spot.group(2), draw(_constants(hostile)),
                                                 f=draw(st.sampled_from(UNARY))) + spot.group(3)
        return text[:spot.start()] + new + text[spot.end():]
    lines = text.split("\n")
    if how == "delete line":
        del lines[draw(st.integers(0, len(lines) - 1))]
        return "\n".join(lines)
    junctions = _JUNCTION.findall(text)
    ends = [i for i, line in enumerate(lines) if line.strip() == "end"]
    if not junctions or not ends:
        return text
    junction, kind = draw(st.sampled_from(junctions)), draw(st.sampled_from(["R", "C", "I"]))
    lines[ends[-1]:ends[-1]] = [f"  {kind} fuzz_{kind} = {draw(_constants(hostile))}",
                                f"  bond {junction} -> fuzz_{kind}"]
    return "\n".join(lines)


# ---- the property ---------------------------------------------------------------------------


def _compiler() -> str:
    compiler = shutil.which("gcc") or shutil.which("cc")
    assert compiler is not None, "a C compiler is needed to check the C target"
    return compiler


def through_the_back_ends(text: str, directory: Path) -> str:
    """Check and compile ``text`` as ``directory/fuzz.bg`` (next to the chapter's library); assert the
    property; return 'error' or 'built'."""
    path = directory / "fuzz.bg"
    path.write_text(text, encoding="utf-8")
    try:
        flat, _ = checked_model(str(path))  # bgc check
        assign(flat)
        system = compile_file(str(path))  # bgc compile --target all --main
        files = compile_system(system, "all", main=True)
    except BgcError as error:
        _assert_reported(error, text, str(path))
        return "error"
    source = directory / "generated"
    write_files(source, files)
    _assert_c_builds(source, [name for name in files if name.endswith(".c")])
    _assert_python_runs(source / next(name for name in files if name.endswith(".py")))
    try:
        fmu_archive(system, cache_dir=directory / "cache")  # built, and validated by FMPy
    except BgcError as error:
        raise AssertionError(render_all(error, {})) from error
    return "built"


def _assert_reported(error: BgcError, text: str, path: str) -> None:
    check_located(error, text, path)
    rendered = render_all(error, getattr(error, "sources", {}) or {path: text})
    assert rendered.endswith("generated.\n") and "a bug of bgc" not in rendered, rendered


def _assert_c_builds(source: Path, c_files: list[str]) -> None:
    result = subprocess.run([_compiler(), *C_FLAGS, "-c", *c_files], cwd=source, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def _assert_python_runs(module_path: Path) -> None:
    module = load_python_module(module_path)
    with np.errstate(all="ignore"):  # a NaN or an overflow is an answer; an exception is not
        p = module.default_parameters()
        x, u, modes = module.x0(p), module.default_inputs(0.0, p), module.initial_modes()
        try:
            derivatives = module.rhs(0.0, x, u, p, modes)
            outputs = module.outputs(0.0, x, u, p, modes)
        except Exception as error:  # noqa: BLE001 -- only the documented failures pass
            if not any(isinstance(error, kind) and words in str(error) for kind, words in RUNTIME_FAILURES):
                raise
            return
    assert np.shape(derivatives) == np.shape(x) and np.ndim(outputs) == 1


def _workdir() -> tempfile.TemporaryDirectory:
    """A directory with the chapter's library beside the model, so that its imports resolve."""
    work = tempfile.TemporaryDirectory(prefix="bgc-fuzz-")
    (Path(work.name) / "lib").symlink_to(ROOT / "models" / "lib")
    return work


@fuzz_settings(12)
@given(text=assembled_models())
def test_assembled_models_give_an_error_or_code_that_builds(text):
    with _workdir() as work:
        through_the_back_ends(text, Path(work))


@fuzz_settings(8)
@given(model=mutated_chapter_models())
def test_mutated_chapter_models_give_an_error_or_code_that_builds(model):
    with _workdir() as work:
        through_the_back_ends(model.text, Path(work))


def test_the_chapter_models_build_unchanged(tmp_path):
    """The starting points of the mutations build, so a mutation is what the property tests."""
    (tmp_path / "lib").symlink_to(ROOT / "models" / "lib")
    assert through_the_back_ends(CHAPTER["shunt_motor"], tmp_path) == "built"
