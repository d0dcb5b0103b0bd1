"""No user name collides with a name the generated code or the FMU glue uses.

``bgc.codegen.names`` renames, inside the generated functions only, the names of the target
languages and their libraries (a quantity ``x`` is ``x_``) and those bgc's generated code defines
(``RESERVED_NAMES``, the model's C functions: a BondGraphTools user's ``x0``).  The tests: a model
that declares every reserved name compiles with every command and keeps the names; a system built
by hand with those names (and the Newton loop that read ``NEWTON_MAX_ITERATIONS``) still generates
code that builds and computes what the plain-named system computes; and every identifier the
templates emit, in every function that holds user quantities, is a user identifier or one the
name table avoids -- so a new global in a template that the lists miss fails here.
"""

from __future__ import annotations

import ast
import re
import shutil
import subprocess

import numpy as np
import pytest
import sympy
import test_codegen_systems as systems
from test_codegen_systems import S, _der, _output, _param, _state, _system

from bgc import cli
from bgc.build import load_backend
from bgc.codegen import build_names, compile_system, write_files
from bgc.codegen.fmi import fmu_sources
from bgc.codegen.names import (
    FMI_HEADER_NAMES,
    RESERVED,
    RESERVED_NAMES,
    model_prefix,
    model_symbols,
    reserved_reason,
)
from bgc.ode import NewtonBlock, Origin

# ---- the front end: every reserved name is the user's to declare -----------------------------------


def _reserved_model_text() -> tuple[str, list[str]]:
    """A file whose last model 'plant' declares every reserved name as a parameter, each 1 except
    the source's effort ``x0 = 3``, into ``C c = 2``; and those names."""
    names = sorted((RESERVED_NAMES | model_symbols("plant")) - {"x0"})
    header = "model fmi2Functions\n  Se s = 1\n  C c = 1\n  bond s -> c\nend\n\n"
    body = "  param x0 = 3\n" + "".join(f"  param {name} = 1\n" for name in names)
    total = " + ".join(names)
    return (header + "model plant\n" + body + "  Se s = x0\n  C c = 2\n  R r = 1\n  1 j\n"
            "  bond s -> j\n  bond j -> r\n  bond j -> c\n"
            f"  output q = c.q\n  output total = {total}\nend\n", ["x0", *names])


@pytest.mark.parametrize("command", [
    ["check"], ["causality"], ["equations"], ["compile", "--target", "c", "--main"], ["compile", "--target", "fmu"],
])
def test_a_model_of_reserved_names_compiles_with_every_command(tmp_path, capsys, command):
    text, _ = _reserved_model_text()
    path = tmp_path / "reserved.bg"
    path.write_text(text, encoding="utf-8")
    extra = ["-o", str(tmp_path / "out")] if command[0] == "compile" else []
    code = cli.main([*command, str(path), *extra])
    captured = capsys.readouterr()
    assert code == 0 and "Traceback" not in captured.err, captured.err


@pytest.mark.parametrize("backend", ["python", "c"])
def test_a_model_of_reserved_names_keeps_them_and_computes(tmp_path, backend):
    """x0 is the source's effort: the RC charges towards q = C x0 = 6 with time constant R C = 2."""
    from bgc import compile_model

    text, names = _reserved_model_text()
    path = tmp_path / "reserved.bg"
    path.write_text(text, encoding="utf-8")
    model = load_backend(compile_model(str(path)), backend, cache_dir=tmp_path / "cache")
    assert sorted(model.PARAMETER_NAMES) == sorted(names)
    p = model.default_parameters()
    x = np.array([1.5])
    # der(q) = (x0 - q/C)/R = 3 - 0.75 exactly
    np.testing.assert_allclose(model.rhs(0.0, x, [], p, model.initial_modes()), [2.25], rtol=1e-15)
    assert model.outputs(0.0, x, [], p, model.initial_modes())[1] == len(names) - 1


def test_every_reserved_name_says_why():
    for name in RESERVED_NAMES:
        assert reserved_reason(name)
    assert reserved_reason("plant_rhs", "plant") == "the generated C of model 'plant' defines the function plant_rhs()"
    assert reserved_reason("x") == reserved_reason("plant_rhs") == ""  # renamed, or free outside model 'plant'


# ---- a system built by hand: renamed, and the code still builds and computes ----------------------


def _reserved_system(name: str = "fmi2Functions"):
    """The Newton-loop system of test_codegen_systems, its parameters named NEWTON_MAX_ITERATIONS and
    NEWTON_TOLERANCE (the constants the Python Newton loop reads), every other reserved name a parameter
    summed into an output, the model named like an FMI header."""
    a, b = S("NEWTON_MAX_ITERATIONS"), S("NEWTON_TOLERANCE")
    x1, x2, z1, z2 = S("x1"), S("x2"), S("loop.z1"), S("loop.z2")
    residuals = (z1 + a * z2**3 - x1, z2 - sympy.tanh(b * z1) - x2)
    jac = tuple(tuple(sympy.diff(r, z) for z in (z1, z2)) for r in residuals)
    block = NewtonBlock((z1, z2), residuals, jac, (x1, x2), Origin("algebraic loop between R1 and R2"))
    others = sorted((RESERVED_NAMES | model_symbols(name) | {"x", "lambda", "numpy", "index"})
                    - {"NEWTON_MAX_ITERATIONS", "NEWTON_TOLERANCE"})
    return _system(
        name,
        [_state("x1", None, "declared: der(x1)", 1), _state("x2", None, "declared: der(x2)", -0.5)],
        [_param("NEWTON_MAX_ITERATIONS", 0.4), _param("NEWTON_TOLERANCE", 1.3), *(_param(n, 1.0) for n in others)],
        [block],
        [_der("x1", -z1, "der(x1) = -z1"), _der("x2", z1 - 2 * z2, "der(x2) = z1 - 2 z2")],
        [_output("z1", z1), _output("z2", z2), _output("total", sum(S(n) for n in others))],
    )


def test_reserved_names_are_renamed_in_a_system_built_by_hand():
    names = build_names(_reserved_system())
    assert names.prefix == "fmi2Functions_model" and names.prefix not in FMI_HEADER_NAMES
    assert model_prefix("plant_fmi2") == "plant_fmi2"
    for flat in RESERVED_NAMES | model_symbols("fmi2Functions"):
        assert names[flat] != flat and names[flat] not in RESERVED, flat


def test_a_system_of_reserved_names_builds_and_computes(tmp_path):
    compiler = shutil.which("gcc") or shutil.which("cc")
    assert compiler is not None, "a C compiler is needed to check the C target"
    system = _reserved_system()
    files = compile_system(system, "all", main=True)
    assert sorted(files) == ["fmi2Functions_model.c", "fmi2Functions_model.h", "fmi2Functions_model.py",
                             "fmi2Functions_model_main.c"]
    write_files(tmp_path / "src", files)
    result = subprocess.run([compiler, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O0", "-o", "main",
                             "fmi2Functions_model.c", "fmi2Functions_model_main.c", "-lm"],
                            cwd=tmp_path / "src", capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    plain = systems.newton_loop()
    reference = load_backend(plain, "python", cache_dir=tmp_path / "cache")
    x = np.array([0.7, -0.2])
    expected = reference.rhs(0.0, x, [], reference.default_parameters(), reference.initial_modes())
    for backend in ("python", "c"):
        model = load_backend(system, backend, cache_dir=tmp_path / "cache")
        p, modes = model.default_parameters(), model.initial_modes()
        # the same Newton iteration on the same numbers: to the last few bits (1e-14 relative)
        np.testing.assert_allclose(model.rhs(0.0, x, [], p, modes), expected, rtol=1e-14)
        assert model.outputs(0.0, x, [], p, modes)[2] == len(p) - 2


def test_the_fmu_of_a_model_named_like_a_file_bgc_adds(tmp_path):
    """'plant_fmi2' has the C file plant_fmi2.c beside the FMI functions plant_fmi2_fmi2.c."""
    from bgc.fmi import export_fmu

    system = systems.rlc()
    system = type(system)(**{**system.__dict__, "name": "plant_fmi2"})
    path, _ = export_fmu(system, tmp_path)
    assert path.name == "plant_fmi2.fmu"
    assert sorted(fmu_sources(system)) == ["modelDescription.xml", "sources/plant_fmi2.c", "sources/plant_fmi2.h",
                                          "sources/plant_fmi2_fmi2.c"]


# ---- the lists cover what the templates emit --------------------------------------------------------


def _rendered(system) -> dict[str, str]:
    files = compile_system(system, "all", main=True)
    files.update({name.removeprefix("sources/"): text for name, text in fmu_sources(system).items()})
    return files


COVERED_SYSTEMS = [*systems.SYSTEMS, "reserved"]


def _build(name: str):
    return _reserved_system() if name == "reserved" else systems.build(name)


def _avoided(name: str) -> bool:
    """A name no user identifier takes: in the name table's reserved set, or with a reserved prefix."""
    return name in RESERVED or name.startswith(("_bgc", "bgc_", "BGC_", "cse_"))


@pytest.mark.parametrize("name", COVERED_SYSTEMS)
def test_python_functions_read_no_name_a_user_identifier_could_take(name):
    system = _build(name)
    users = set(build_names(system).identifiers.values()) - {"t"}
    (module,) = [text for file, text in _rendered(system).items() if file.endswith(".py")]
    checked = []
    for function in ast.parse(module).body:
        if not isinstance(function, ast.FunctionDef) or function.name.startswith("_bgc"):
            continue  # a helper is its own scope, over its own arguments
        used = {n.id for n in ast.walk(function) if isinstance(n, ast.Name)} | {a.arg for a in function.args.args}
        if not used & users:
            continue  # no user quantity in this function: nothing of the user's can shadow its names
        strangers = sorted(n for n in used - users if not _avoided(n) and not re.fullmatch(r"cse_\d+", n))
        assert strangers == [], f"{function.name}() uses names a user quantity could take: {strangers}"
        checked.append(function.name)
    assert {"rhs", "outputs"} <= set(checked)
    exported = ast.literal_eval(re.search(r"^__all__ = (\[.*?\])$", module, re.S | re.M).group(1))
    assert set(exported) <= RESERVED_NAMES


def _c_code(text: str) -> str:
    """C without comments, string and character literals, and preprocessor lines other than #define."""
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = re.sub(r'"(\\.|[^"\\])*"' + r"|'(\\.|[^'\\])*'", '""', text)
    return "\n".join(line for line in text.split("\n") if not line.lstrip().startswith("#")
                     or line.lstrip().startswith("#define"))


_C_FUNCTION = re.compile(r"^(\w[^\n;(]*)\([^\n;]*\)\n\{\n(.*?)^\}", re.S | re.M)
_IDENTIFIER = re.compile(r"(?<![.\w])[A-Za-z_]\w*")


@pytest.mark.parametrize("name", COVERED_SYSTEMS)
def test_c_functions_use_no_name_a_user_identifier_could_take(name):
    system = _build(name)
    names = build_names(system)
    users = set(names.identifiers.values()) - {"t"}
    files = _rendered(system)
    code = _c_code(files[f"{names.prefix}.c"])
    macros = set(re.findall(r"^#define (\w+)", _c_code(files[f"{names.prefix}.h"]), re.M))
    symbols = model_symbols(system.name)

    def known(identifier: str) -> bool:
        return (_avoided(identifier) or identifier in users or identifier in macros or identifier in symbols
                or re.fullmatch(rf"{names.prefix}_\w+_part\d+", identifier) is not None)

    checked = []
    for head, body in _C_FUNCTION.findall(code):
        if head.split()[-1].startswith("bgc_"):
            continue  # a helper is its own scope, over its own arguments
        identifiers = set(_IDENTIFIER.findall(body))
        if identifiers & users:
            assert sorted(i for i in identifiers if not known(i)) == [], head
            checked.append(head.split()[-1])
    assert {f"{names.prefix}_rhs", f"{names.prefix}_outputs"} <= set(checked)
    assert all(m.startswith((names.macro_prefix + "_", "BGC_")) for m in macros)


@pytest.mark.parametrize("name", COVERED_SYSTEMS)
def test_the_glue_names_only_what_the_model_header_declares(name):
    """The driver and the FMI functions call the model through <model>.h only, and include only
    files bgc writes or the FMI headers."""
    system = _build(name)
    names = build_names(system)
    files = _rendered(system)
    header = files[f"{names.prefix}.h"]
    declared = set(re.findall(rf"\b({names.prefix}_\w+)\(", header)) | set(re.findall(r"^#define (\w+)", header, re.M))
    assert declared >= model_symbols(system.name)
    for glue in (f"{names.prefix}_main.c", f"{names.prefix}_fmi2.c"):
        code = _c_code(files[glue])
        used = {i for i in _IDENTIFIER.findall(code) if i.startswith((names.prefix + "_", names.macro_prefix + "_"))}
        assert used <= declared, sorted(used - declared)
        for included in re.findall(r'^#include "([^"]+)"', files[glue], re.M):
            assert included in files or included.removesuffix(".h") in FMI_HEADER_NAMES, included
