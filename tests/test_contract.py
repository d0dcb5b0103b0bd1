"""bgc.contract: one definition of a compiled model, which both backends, the loaders and the simulator follow."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import bgc
from bgc import contract
from bgc.build import CModel, load_backend, load_python_module
from bgc.codegen import compile_system, write_files
from bgc.diagnostics import BgcError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def shunt_motor(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    directory = ROOT / "generated" / "shunt_motor"
    return load_backend(directory, "python", cache_dir=cache), load_backend(directory, "c", cache_dir=cache)


def test_simulate_takes_either_backend_as_it_is(shunt_motor):
    """bgc.simulate(compiled) with a CModel: no adapter, the same numbers as the Python module."""
    py, c = shunt_motor
    assert isinstance(c, CModel)
    runs = [bgc.simulate(model, 3.0, parameters={"M_load": 0.0}, rtol=1e-10, atol=1e-10) for model in (py, c)]
    # Python and C evaluate the same expressions: the runs agree far below the tolerance
    assert runs[1]["omega"][-1] == pytest.approx(runs[0]["omega"][-1], rel=1e-9)
    assert runs[0]["omega"][-1] > 100.0


def test_both_backends_satisfy_the_protocol_and_name_everything_in_the_contract(shunt_motor):
    for model in shunt_motor:
        assert isinstance(model, contract.CompiledModel)
        assert contract.missing_names(model) == []
        assert model.CONTRACT_VERSION == contract.CONTRACT_VERSION


def test_simulate_refuses_what_is_not_a_compiled_model():
    system = bgc.compile_model(str(ROOT / "models" / "shunt_motor.bg"))
    with pytest.raises(TypeError, match="needs a compiled model"):
        bgc.simulate(system, 1.0)


def test_the_header_declares_every_c_function_of_the_table():
    header = (ROOT / "generated" / "shunt_motor" / "shunt_motor.h").read_text()
    declared = re.findall(r"^(?:void|int|const char \*)[^;(]*\([^;]*\);$", header, re.M)
    assert [d.removesuffix(";") for d in declared] == [contract.c_declaration(f, "shunt_motor")
                                                      for f in contract.C_FUNCTIONS]
    assert "#define SHUNT_MOTOR_CONTRACT_VERSION " + str(contract.CONTRACT_VERSION) in header
    for status in contract.Status:
        assert f"#define SHUNT_MOTOR_{status.name} {int(status)}" in header


def test_the_python_module_defines_every_function_with_the_contract_arguments():
    import inspect

    module = load_python_module(ROOT / "generated" / "shunt_motor" / "shunt_motor.py")
    for function in contract.PYTHON_FUNCTIONS:
        assert tuple(inspect.signature(getattr(module, function.name)).parameters) == function.python_arguments
    assert tuple(module.__all__) == tuple(name for name, _ in contract.METADATA) + tuple(
        f.name for f in contract.PYTHON_FUNCTIONS) + contract.PYTHON_EXTRAS


def test_cmodel_ctypes_signatures_come_from_the_table(shunt_motor):
    import ctypes

    _, c = shunt_motor
    for function in contract.C_FUNCTIONS:
        bound = getattr(c._lib, f"shunt_motor_{function.name}")
        kinds = [ctypes.c_double if a.kind == "time" else ctypes.c_int if a.kind in ("event", "index")
                 else ctypes.c_void_p for a in function.arguments]
        assert list(bound.argtypes) == kinds, function.name


def test_a_module_of_another_contract_version_is_refused(tmp_path):
    files = compile_system(bgc.compile_model(str(ROOT / "models" / "shunt_motor.bg")), "python")
    old = {name: text.replace(f"CONTRACT_VERSION = {contract.CONTRACT_VERSION}", "CONTRACT_VERSION = 1", 1)
           for name, text in files.items()}
    write_files(tmp_path, old)
    with pytest.raises(BgcError, match="generated for another version of bgc .*regenerate it"):
        load_python_module(tmp_path / "shunt_motor.py")


def test_status_codes_map_to_the_python_exceptions():
    assert [s.exception for s in contract.Status][1:] == ["numpy.linalg.LinAlgError", "ArithmeticError",
                                                          "IndexError"]
    assert len({s.text for s in contract.Status}) == len(contract.Status)


def test_reserved_names_hold_what_the_generated_code_emits():
    for name in ("rhs", "input_jacobian", "default_inputs", "u", "x", "p", "modes", "out", "event", "t",
                 "STATE_NAMES", "INPUT_NAMES", "CONTRACT_VERSION", "rhs_vectorized", "TIME_EVENTS", "numpy", "math",
                 "state_name", "event_direction"):
        assert name in contract.RESERVED_NAMES, name
    assert {"bgc_", "_bgc", "cse_", "fmi2"} <= set(contract.RESERVED_PREFIXES)
    from bgc.codegen.names import RESERVED

    assert contract.RESERVED_NAMES <= RESERVED  # the identifier table renames any user name among them


def test_a_user_state_named_like_the_inputs_argument_is_renamed():
    from bgc.codegen import build_names

    system = bgc.compile_model(str(ROOT / "tests" / "models" / "rc_input.bg"))
    names = build_names(system)
    assert names["u"] == "u_" and "u" not in {names[n] for n in names.identifiers if n != "u"}
    module = load_backend(system, "python")
    p = module.default_parameters()
    x = np.array([0.25])
    assert module.rhs(0.0, x, [3.0], p, module.initial_modes())[0] == pytest.approx((3.0 - 0.25 / 0.5) / 2.0)
