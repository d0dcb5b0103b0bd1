"""Large models: C function bodies split into parts compute exactly what the unsplit bodies do.

The split (``bgc/codegen/parts.py``) only happens above ``SPLIT_STATEMENTS`` statements, which no
chapter model reaches; here the thresholds are lowered so that every chapter model is split into
parts of a few statements -- steps, linear and Newton blocks, CSE temporaries, results, loads and
stores across parts all occur -- and the split C must compile warning-free and agree with the
generated Python (which is never split) to 1e-12 in every function.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import test_codegen_systems as systems

from bgc.build import load_backend
from bgc.codegen import compile_system, parts, write_files
from bgc.codegen.context import build_context, common_subexpressions
from bgc.codegen.names import build_names
from bgc.pipeline import compile_file

ROOT = Path(__file__).resolve().parents[1]
MODELS = sorted(p.stem for p in (ROOT / "models").glob("*.bg"))
STRICT_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]


@pytest.fixture
def tiny_parts(monkeypatch):
    monkeypatch.setattr(parts, "SPLIT_STATEMENTS", 2)
    monkeypatch.setattr(parts, "PART_STATEMENTS", 2)


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("bgc-cache")


def _system(name: str):
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        return compile_file(f"models/{name}.bg")
    finally:
        os.chdir(cwd)


@pytest.mark.parametrize("name", MODELS + [f"systems.{s}" for s in systems.SYSTEMS])
def test_split_c_compiles_and_agrees_with_python(name, tiny_parts, tmp_path, cache_dir):
    """The chapter models, and the hand-built systems with linear and Newton blocks."""
    system = systems.build(name.split(".")[1]) if name.startswith("systems.") else _system(name)
    name = system.name
    ctx = build_context(system, build_names(system), "c", common_subexpressions(system, build_names(system)))
    bodies = (ctx.x0, ctx.rhs, ctx.outputs_body, ctx.jacobian, ctx.events_body, ctx.guards)
    assert ctx.split and ctx.rhs.parts
    assert all(len(p.steps) + len(p.temporaries) + len(p.results) <= 2 for b in bodies for p in b.parts)
    write_files(tmp_path, compile_system(system, "all"))
    compiler = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    result = subprocess.run([compiler, *STRICT_FLAGS, "-c", str(tmp_path / f"{name}.c"), "-o",
                             str(tmp_path / f"{name}.o")], capture_output=True, text=True)
    assert result.returncode == 0 and result.stderr == "", result.stderr
    py, c = load_backend(tmp_path, "python", cache_dir=cache_dir), load_backend(tmp_path, "c", cache_dir=cache_dir)
    rng = np.random.default_rng(3)
    p0, m0 = py.default_parameters(), py.initial_modes()
    np.testing.assert_allclose(c.x0(p0), py.x0(p0), rtol=1e-12, atol=1e-12)
    with np.errstate(all="ignore"):
        for _ in range(4):
            x = py.x0(p0) * rng.uniform(0.8, 1.2, len(py.x0(p0))) + rng.uniform(0.05, 0.5, len(py.x0(p0)))
            t = float(rng.uniform(0.0, 1.0))
            u = py.default_inputs(t, p0)
            for function in ("rhs", "outputs", "jacobian", "output_jacobian", "events", "guards"):
                expected = np.asarray(getattr(py, function)(t, x, u, p0, m0), dtype=float)
                scale = max(1.0, float(np.max(np.abs(expected)))) if expected.size else 1.0
                np.testing.assert_allclose(getattr(c, function)(t, x, u, p0, m0), expected, rtol=1e-12,
                                           atol=1e-12 * scale, err_msg=f"{name}.{function}")


def test_models_below_the_threshold_are_not_split():
    system = _system("shunt_motor")
    ctx = build_context(system, build_names(system), "c")
    assert not ctx.split and not ctx.rhs.parts and "BGC_NOINLINE" not in compile_system(system, "c")["shunt_motor.c"]
