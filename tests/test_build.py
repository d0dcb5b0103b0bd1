"""bgc.build: compiling the C target, the cache, and the C backend behind the Python interface."""

from __future__ import annotations

import shutil
from dataclasses import replace

import numpy as np
import pytest
import sympy
import test_codegen_systems as systems
from test_codegen_systems import S, _der, _param, _state, _system

from bgc import build
from bgc.codegen import compile_system, write_files
from bgc.diagnostics import BgcError
from bgc.ode import NewtonBlock, Origin


def test_a_c_compiler_is_available():
    """The C target is part of the product: its tests must run, not skip."""
    assert shutil.which("gcc") or shutil.which("cc")


def _c_sources(system) -> dict[str, str]:
    return {n: t for n, t in compile_system(system, "c").items()}


def test_build_is_cached_by_content(tmp_path):
    sources = _c_sources(systems.rlc())
    first = build.build_shared_library(sources, tmp_path)
    assert not first.cached and first.path.is_file() and first.path.parent.parent == tmp_path / "c"
    second = build.build_shared_library(sources, tmp_path)
    assert second.cached and second.path == first.path
    edited = dict(sources, **{"rlc.c": sources["rlc.c"] + "\n/* changed */\n"})
    third = build.build_shared_library(edited, tmp_path)
    assert not third.cached and third.path != first.path
    assert [p.name for p in (tmp_path / "c").iterdir() if p.name.startswith(".")] == []  # no leftovers


def test_cache_directory_comes_from_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("BGC_CACHE_DIR", str(tmp_path / "cache"))
    assert build.cache_directory() == tmp_path / "cache"
    result = build.build_shared_library(_c_sources(systems.rlc()))
    assert tmp_path / "cache" in result.path.parents
    monkeypatch.delenv("BGC_CACHE_DIR")
    assert build.cache_directory().parts[-2:] == (".cache", "bgc")


def test_compiler_and_flags_are_part_of_the_key(tmp_path, monkeypatch):
    sources = _c_sources(systems.rlc())
    plain = build.build_shared_library(sources, tmp_path)
    monkeypatch.setenv("CC", f"{shutil.which('gcc') or shutil.which('cc')} -DBGC_TEST_FLAG=1")
    flagged = build.build_shared_library(sources, tmp_path)
    assert flagged.path != plain.path and not flagged.cached


def test_missing_compiler_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/bin/no-such-cc")
    with pytest.raises(BgcError, match="no C compiler found: '/nonexistent/bin/no-such-cc' is not on PATH"):
        build.build_shared_library(_c_sources(systems.rlc()), tmp_path)


def test_compiler_errors_are_reported(tmp_path):
    with pytest.raises(BgcError, match=r"the C compiler failed on broken\.c"):
        build.build_shared_library({"broken.c": "int f(void) { return }\n"}, tmp_path)


def test_load_backend_from_a_generated_directory(tmp_path):
    write_files(tmp_path / "gen", compile_system(systems.bouncing(), "all"))
    py = build.load_backend(tmp_path / "gen", "python", cache_dir=tmp_path / "cache")
    c = build.load_backend(tmp_path / "gen", backend="c", cache_dir=tmp_path / "cache")
    assert isinstance(c, build.CModel) and c.BACKEND == "c"
    assert c.STATE_NAMES == py.STATE_NAMES == ("ball.h", "ball.v")
    p, modes = py.default_parameters(), py.initial_modes()
    x = np.array([1.0, 0.5])
    u = py.default_inputs(0.6, p)
    np.testing.assert_array_equal(c.rhs(0.6, x, u, p, modes), py.rhs(0.6, x, u, p, modes))
    with pytest.raises(ValueError, match="unknown backend"):
        build.load_backend(tmp_path / "gen", "fortran")


def test_c_backend_checks_array_sizes(tmp_path):
    c = build.load_backend(systems.rlc(), "c", cache_dir=tmp_path)
    p = c.default_parameters()
    with pytest.raises(ValueError, match=r"state of shape \(3,\), expected \(2,\)"):
        c.rhs(0.0, np.zeros(3), [], p, [])
    with pytest.raises(ValueError, match="parameter vector"):
        c.rhs(0.0, np.zeros(2), [], p[:2], [])
    with pytest.raises(IndexError):
        c.apply_event(0, 0.0, np.zeros(2), [], p, [])


def test_c_backend_results_are_fresh_arrays_and_safe_across_threads(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    c = build.load_backend(systems.rlc(), "c", cache_dir=tmp_path)
    py = build.load_backend(systems.rlc(), "python", cache_dir=tmp_path)
    p = c.default_parameters()
    first = c.rhs(0.0, np.array([1.0, 0.0]), [], p, [])
    second = c.rhs(0.0, np.array([0.0, 1.0]), [], p, [])
    assert not np.array_equal(first, second)  # the first result is not overwritten by the second call
    states = [np.array([np.sin(k), np.cos(3 * k)]) for k in range(400)]
    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda x: c.rhs(0.0, x, [], p, []), states))
    for x, got in zip(states, results, strict=True):  # 1e-12: C and Python differ only by rounding
        np.testing.assert_allclose(got, py.rhs(0.0, x, [], p, []), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("backend", ["python", "c"])
def test_singular_linear_block_raises(backend, tmp_path):
    model = build.load_backend(systems.cart_pendulum(), backend, cache_dir=tmp_path)
    p = model.default_parameters()
    for name in ("m1", "m2", "J"):  # a massless cart and pendulum: the mass matrix is zero
        p[model.PARAMETER_NAMES.index(name)] = 0.0
    with pytest.raises(np.linalg.LinAlgError):
        model.rhs(0.0, model.x0(p), [], p, model.initial_modes())


def no_root() -> object:
    """z^2 + 1 = 0 has no real root: Newton's method wanders and must give up."""
    z = S("z")
    block = NewtonBlock((z,), (z**2 + 1,), ((2 * z,),), (S("x") + sympy.Rational(1, 2),), Origin("impossible loop"))
    return _system("no_root", [_state("x", None, "x", 0.1)], [_param("unused", 1.0)], [block],
                   [_der("x", z, "der(x) = z")], [])


@pytest.mark.parametrize("backend", ["python", "c"])
def test_newton_failure_raises(backend, tmp_path):
    model = build.load_backend(no_root(), backend, cache_dir=tmp_path)
    p = model.default_parameters()
    with pytest.raises(ArithmeticError, match="did not converge"):
        model.rhs(0.0, model.x0(p), [], p, model.initial_modes())


def test_names_of_the_library_must_match_the_module(tmp_path):
    good = compile_system(systems.rlc(), "all")
    bad = dict(good, **{"rlc.py": good["rlc.py"].replace("    'C1.q',\n", "    'C1.charge',\n", 1)})
    write_files(tmp_path / "gen", bad)
    with pytest.raises(BgcError, match="state names"):
        build.load_backend(tmp_path / "gen", "c", cache_dir=tmp_path / "cache")


def test_system_is_generated_into_the_cache_once(tmp_path):
    system = replace(systems.rlc(), name="rlc_cached")
    build.load_backend(system, "python", cache_dir=tmp_path)
    build.load_backend(system, "python", cache_dir=tmp_path)
    assert len(list((tmp_path / "src").iterdir())) == 1
