"""Generated C -> shared library -> the same Python interface as the generated Python module.

``build_shared_library`` compiles a model's ``.c``/``.h`` with the system C compiler (``$CC`` or
``cc``) into a cache directory keyed by the sha256 of the sources, the compiler and the flags
(``$BGC_CACHE_DIR`` or ``~/.cache/bgc``), so an unchanged model is never rebuilt.
``load_backend`` gives a consumer one object whatever the backend: the generated Python module
itself, or a ``CModel`` that calls the library through ctypes with the module's names, signatures
and return values, so a simulator switches with one argument.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy

from . import contract
from .codegen import compile_system, write_files
from .diagnostics import BgcError, Diagnostic
from .ode import OdeSystem

__all__ = ["Artifacts", "BuildResult", "CModel", "build_artifacts", "build_shared_library", "cache_directory",
           "find_compiler", "load_backend", "load_python_module", "BUILD_FLAGS"]

BUILD_FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared")
LINK_FLAGS = ("-lm",)
_LIBRARY_SUFFIX = {"darwin": ".dylib", "win32": ".dll"}.get(sys.platform, ".so")



@dataclass(frozen=True)
class BuildResult:
    path: Path  # the shared library
    cached: bool  # True if it was already in the cache


def cache_directory() -> Path:
    """``$BGC_CACHE_DIR``, else ``~/.cache/bgc``."""
    return Path(os.environ.get("BGC_CACHE_DIR") or Path.home() / ".cache" / "bgc")


def find_compiler() -> list[str]:
    """The C compiler command: ``$CC`` (may carry flags) or ``cc``; a BgcError if there is none."""
    command = shlex.split(os.environ.get("CC") or "cc")
    resolved = shutil.which(command[0]) if command else None
    if resolved is None:
        wanted = os.environ.get("CC") or "cc"
        raise BgcError([Diagnostic(
            f"no C compiler found: '{wanted}' is not on PATH; install a C compiler (gcc or clang) or set "
            "CC to one, or use the Python backend", None)])
    return [resolved, *command[1:]]


def build_shared_library(sources: dict[str, str], cache_dir: str | Path | None = None,
                         name: str | None = None) -> BuildResult:
    """Compile the ``.c`` files of ``sources`` (file name -> text, with the headers they include) to a library.

    ``name`` is the library's stem; by default that of the one ``.c`` file."""
    c_files = sorted(n for n in sources if n.endswith(".c"))
    if not c_files or (name is None and len(c_files) != 1):
        raise ValueError(f"expected exactly one .c file, or a library name, got {c_files}")
    compiler = find_compiler()
    key = _build_key(sources, compiler, name)
    target_dir = Path(cache_dir or cache_directory()) / "c" / key
    library = target_dir / ((name or Path(c_files[0]).stem) + _LIBRARY_SUFFIX)
    if library.is_file():
        return BuildResult(library, True)
    target_dir.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(dir=target_dir.parent, prefix=f".{key}-"))
    try:
        _compile(compiler, sources, c_files, work, library.name)
        try:
            os.replace(work, target_dir)  # atomic; fails if a concurrent build of the same key won
        except OSError:
            if not library.is_file():
                raise
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return BuildResult(library, False)


def load_backend(system_or_dir: OdeSystem | str | Path, backend: str = "python",
                 cache_dir: str | Path | None = None):
    """The model behind one interface: the generated Python module, or its C twin (``CModel``).

    ``system_or_dir`` is an ``OdeSystem`` (generated into the cache first) or a directory holding
    generated files (``generated/<model>/``)."""
    built = build_artifacts(system_or_dir, backend, cache_dir)
    module = load_python_module(built.module)
    if built.library is None:
        return module
    return CModel(built.library, module, built.prefix)


@dataclass(frozen=True)
class Artifacts:
    """The files a loaded model is made of: its generated Python module and, for the C backend, the
    shared library (model and runtime) with its symbols' prefix."""

    module: Path
    library: Path | None
    prefix: str


def build_artifacts(system_or_dir: OdeSystem | str | Path, backend: str = "python",
                    cache_dir: str | Path | None = None) -> Artifacts:
    """Generate (into the cache) and, for ``backend`` 'c', build what ``load_backend`` loads."""
    if backend not in ("python", "c"):
        raise ValueError(f"unknown backend {backend!r}; expected 'python' or 'c'")
    files = _files_of(system_or_dir, cache_dir)
    directory = _materialise(system_or_dir, files, cache_dir)
    module = directory / _one(files, ".py")
    if backend == "python":
        return Artifacts(module, None, module.stem)
    stem = Path(_one(files, ".c")).stem
    sources = {name: text for name, text in files.items() if name.endswith((".c", ".h"))}
    sources.update(_runtime_sources(stem, sources[f"{stem}.h"]))
    return Artifacts(module, build_shared_library(sources, cache_dir, name=stem).path, stem)


def _runtime_sources(stem: str, header: str) -> dict[str, str]:
    """The simulation runtime of the model (``<stem>_runtime.c``), for its macro prefix in the header."""
    from .codegen.driver import runtime_sources

    found = re.search(r"^#define (\w+)_N_STATES\b", header, re.M)
    if found is None:
        raise BgcError([Diagnostic(f"{stem}.h: no {stem.upper()}_N_STATES: not a header bgc generated", None)])
    return runtime_sources(stem, found.group(1))


def load_python_module(path: str | Path) -> ModuleType:
    """Import a generated module from its file, under a name unique to its content; it must
    implement this bgc's contract (``bgc.contract``), else the error says to regenerate it."""
    path = Path(path)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    spec = importlib.util.spec_from_file_location(f"_bgc_generated_{path.stem}_{digest}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    version = getattr(module, "CONTRACT_VERSION", None)
    missing = contract.missing_names(module)
    if version != contract.CONTRACT_VERSION or missing:
        found = f"contract version {version}" if version is not None else "no contract version"
        raise BgcError([Diagnostic(
            f"{path}: generated for another version of bgc ({found}, this bgc implements "
            f"{contract.CONTRACT_VERSION}{'; missing ' + ', '.join(missing) if missing else ''}): "
            "regenerate it with `bgc compile`", None)])
    return module


class CModel:
    """A compiled model with the interface of its generated Python module (``bgc.contract``).

    Its methods are made from the contract's function table: arrays are checked for size before
    they reach C, ``out`` becomes the result, and an error status from C becomes the exception the
    Python module raises (``numpy.linalg.LinAlgError``, ``ArithmeticError``, ``IndexError``).
    ``rhs_vectorized`` and ``outputs_vectorized`` loop over the columns.

    The functions of the state (``rhs``, ``outputs``, ...) are what an integrator calls thousands
    of times, so their array arguments are copied into buffers owned by this object whose
    addresses are taken once: numpy's ctypes conversion of several arrays per call would cost
    several times the model's own work.  A lock keeps the buffers consistent when threads share
    one model (ctypes releases the GIL)."""

    BACKEND = "c"

    def __init__(self, library: Path, module: ModuleType, prefix: str):
        self.library_path = Path(library)
        self._lib = ctypes.CDLL(str(self.library_path))
        self._prefix = prefix
        for name, _ in contract.METADATA:
            setattr(self, name, getattr(module, name))
        self._sizes = _sizes(module)
        self._declare()
        self._check_names()
        self._lock = threading.Lock()
        self._buffers = {a.name: numpy.zeros(self._length(a)) for a in contract.STATE_ARGUMENTS if a.array}
        self._addresses = [ctypes.c_void_p(self._buffers[a.name].ctypes.data) if a.array else None
                           for a in contract.STATE_ARGUMENTS]
        self._results: dict[str, tuple] = {}
        self._band = None
        self.TIME_EVENTS = self.time_events
        self.PERIODIC_EVENTS = self.periodic_events

    # -- whole runs in C --
    def run(self, t_start: float, t_end: float, x0, p, modes, rtol: float, atol: float, grid, inputs,
            row: Callable[[float, list, list, list, list, int], bool],
            event: Callable[[float, int, bool, list], bool], method: str = contract.NATIVE_ALIAS,
            max_steps: int = 0) -> tuple[int, str, tuple[int, ...]]:
        """Simulate in C (``<model>_runtime.c``): ``row(t, x, u, y, modes, kind)`` (lists of floats) at
        every grid instant (kind 0) and before (1) and after (2) every event instant, ``event(t, k,
        fired, modes)`` for every event whose function crossed; either returns True to stop.  ``inputs`` is
        ``InputSignals.tables()``.  Returns (status: 0, or the runtime's exit code), the runtime's
        message, and its counts (steps, rejected, aimed, breaks, events, rhs calls).  ``method`` is one
        of ``contract.NATIVE_METHODS`` (or ``native``, the default), ``max_steps`` the step budget (0:
        none); the implicit method gets the states' band order (``bgc.codegen.banded``)."""
        n_x, n_u, n_y, n_m = (len(self.STATE_NAMES), len(self.INPUT_NAMES), len(self.OUTPUT_NAMES),
                              len(self.MODE_NAMES))
        simulate = self._simulate_function()

        def on_row(t, x, u, y, m, kind):
            return 1 if row(t, _copied(x, n_x), _copied(u, n_u), _copied(y, n_y), _copied(m, n_m), kind) else 0

        def on_event(t, k, fired, m):
            return 1 if event(t, k, bool(fired), _copied(m, n_m)) else 0

        row_fn, event_fn = _ROW_FN(on_row), _EVENT_FN(on_event)
        kinds, rows, offsets, times, values = inputs
        arrays = [numpy.ascontiguousarray(a, dtype=numpy.float64) for a in (x0, p, modes, grid, times, values)]
        integers = [numpy.ascontiguousarray(kinds, dtype=numpy.intc), numpy.ascontiguousarray(rows, dtype=numpy.int_),
                    numpy.ascontiguousarray(offsets, dtype=numpy.int_)]
        message = ctypes.create_string_buffer(2048)
        counts = (ctypes.c_long * 6)()
        x0_, p_, m_, grid_, times_, values_ = (_pointer(a) for a in arrays)
        kinds_, rows_, offsets_ = (_pointer(a) for a in integers)
        number = contract.native_method(method)
        band = self._band_order() if contract.NATIVE_METHODS[number].stiff else None
        order = numpy.ascontiguousarray(band.order if band and band.order else (0,), dtype=numpy.intc)
        status = simulate(float(t_start), float(t_end), x0_, p_, m_, float(rtol), float(atol), grid_, len(arrays[3]),
                          kinds_, rows_, offsets_, times_, values_, row_fn, event_fn, message, len(message), counts,
                          number, int(max_steps), _pointer(order), band.lower if band else 0,
                          band.upper if band else 0)
        return int(status), message.value.decode("utf-8", "replace"), tuple(counts)

    def _simulate_function(self):
        function = self._fn("simulate")
        if function.argtypes is None:
            double, pointer, long = ctypes.c_double, ctypes.c_void_p, ctypes.c_long
            function.restype = ctypes.c_int
            function.argtypes = (double, double, pointer, pointer, pointer, double, double, pointer, long, pointer,
                                 pointer, pointer, pointer, pointer, _ROW_FN, _EVENT_FN, ctypes.c_char_p, ctypes.c_int,
                                 pointer, ctypes.c_int, long, pointer, ctypes.c_int, ctypes.c_int)
        return function

    def _band_order(self):
        """The band order of the states for the implicit method, from ``JACOBIAN_SPARSITY`` (once)."""
        if self._band is None:
            from .codegen.banded import band_order
            self._band = band_order(len(self.STATE_NAMES), self.JACOBIAN_SPARSITY)
        return self._band

    # -- the Python twins of rhs and outputs --
    def rhs_vectorized(self, t, x, *arguments) -> numpy.ndarray:
        return self._columns(self.rhs, t, x, arguments)

    def outputs_vectorized(self, t, x, *arguments) -> numpy.ndarray:
        return self._columns(self.outputs, t, x, arguments)

    # -- plumbing --
    def _fn(self, name: str):
        return getattr(self._lib, f"{self._prefix}_{name}")

    def _declare(self) -> None:
        """The ctypes signatures of the library's functions, from the contract (see the generated header)."""
        for function in contract.C_FUNCTIONS:
            c_function = self._fn(function.name)
            c_function.restype = _RESTYPES[function.returns]
            c_function.argtypes = tuple(_ARGTYPES.get(a.kind, ctypes.c_void_p) for a in function.arguments)

    def _check_names(self) -> None:
        """The library and the Python module must describe the same model."""
        for function in contract.C_FUNCTIONS:
            if function.returns != "name" or not function.name.endswith("_name"):
                continue
            kind = function.name.removesuffix("_name")
            names = getattr(self, f"{kind.upper()}_NAMES")
            compiled = tuple(self._fn(function.name)(i).decode("utf-8") for i in range(len(names)))
            if compiled != tuple(names):
                raise BgcError([Diagnostic(f"{self.library_path}: {kind} names {compiled} do not match "
                                           f"the generated Python module's {tuple(names)}", None)])

    def _length(self, argument: contract.Argument) -> int:
        return math.prod(self._sizes[count] * (2 if count == "periodic_events" else 1) for count in argument.size)

    def _vector(self, values, argument: contract.Argument) -> numpy.ndarray:
        array = numpy.ascontiguousarray(values, dtype=numpy.float64)
        length = self._length(argument)
        if array.shape != (length,):
            raise ValueError(f"{_WHAT.get(argument.name, argument.name)} of shape {array.shape}, expected ({length},)")
        return array

    def _invoke(self, function: contract.Function, values: tuple):
        """Call ``function`` of the library with the Python arguments ``values``; its Python result."""
        if len(values) != len(function.python_arguments):
            raise TypeError(f"{function.name}() takes {len(function.python_arguments)} arguments "
                            f"({', '.join(function.python_arguments)}), {len(values)} given")
        if function.arguments[:len(contract.STATE_ARGUMENTS)] == contract.STATE_ARGUMENTS and function.out:
            return self._state_call(function, values)
        given = dict(zip(function.python_arguments, values, strict=True))
        arrays, call = {}, []
        for argument in function.arguments:
            if argument.kind == "time":
                call.append(float(given[argument.name]))
            elif argument.kind in ("event", "index"):
                call.append(int(given[argument.name]))
            else:
                if argument.kind == "out":
                    array = numpy.zeros(self._length(argument))
                else:
                    array = self._vector(given[argument.name], argument)
                    array = array.copy() if argument.kind == "inout" else array
                arrays[argument.name] = array
                call.append(array.ctypes.data_as(ctypes.c_void_p))
        status = self._fn(function.name)(*call)
        if function.returns == "status":
            self._raise_for(status, f"event {given['event']}" if "event" in given else function.name, given.get("t"))
        if function.python_result == "state_and_modes":
            return arrays["x"], arrays["modes"]
        if function.python_result == "modes":
            return arrays["modes"]
        return self._result(function, arrays["out"])

    def _state_call(self, function: contract.Function, values: tuple):
        """A function of the state through the argument buffers; a fresh result array."""
        name = function.name
        if name not in self._results:
            out = numpy.zeros(self._length(function.out))
            self._results[name] = (self._fn(name), out, ctypes.c_void_p(out.ctypes.data))
        c_function, out, out_address = self._results[name]
        with self._lock:
            for argument, value in zip(contract.STATE_ARGUMENTS, values, strict=True):
                if argument.array:
                    self._load(value, argument)
            call = [float(v) if a.kind == "time" else address
                    for a, v, address in zip(contract.STATE_ARGUMENTS, values, self._addresses, strict=True)]
            status = c_function(*call, out_address)
            result = out.copy()
        self._raise_for(status, name, values[0])
        return self._result(function, result)

    def _load(self, values, argument: contract.Argument) -> None:
        buffer = self._buffers[argument.name]
        if type(values) is not numpy.ndarray or values.shape != buffer.shape:
            values = self._vector(values, argument)  # converts a sequence, or raises for a wrong shape
        buffer[...] = values

    def _result(self, function: contract.Function, out: numpy.ndarray):
        if function.python_result == "tuple":
            return tuple(float(v) for v in out)
        if function.python_result == "matrix":
            rows, columns = (self._sizes[c] for c in function.out.size)
            return out.reshape(rows, columns)
        if function.python_result == "periods":
            return out.reshape(self._sizes["periodic_events"], 2)
        return out

    def _raise_for(self, status: int, what: str, t=None) -> None:
        """The exception the Python module raises for the same failure, naming the block and the time."""
        if status == contract.Status.OK:
            return
        try:
            kind, block = contract.split_status(status)
        except ValueError:
            raise RuntimeError(f"{self.MODEL_NAME}: {what}: status {status}") from None
        if kind == contract.Status.ERROR_EVENT:
            raise IndexError(f"{what} out of range: the model has {len(self.EVENT_DIRECTIONS)} events")
        where = self.BLOCK_DESCRIPTIONS[block] if block is not None and block < len(self.BLOCK_DESCRIPTIONS) else None
        at = "" if t is None else f" at t = {float(t)!r}"
        raise _EXCEPTIONS[kind.exception](f"{where or self.MODEL_NAME + ': ' + what}: {kind.failure}{at}")

    def _columns(self, function, t, x, arguments) -> numpy.ndarray:
        x = numpy.asarray(x, dtype=float)
        if x.ndim == 1:
            return function(t, x, *arguments)
        times = numpy.broadcast_to(numpy.asarray(t, dtype=float), x.shape[1:])
        return numpy.stack([function(times[k], x[:, k], *arguments) for k in range(x.shape[1])], axis=-1)


def _method(function: contract.Function):
    """A CModel method calling the C function of ``function`` (the contract's Python signature)."""

    def method(self, *values):
        return self._invoke(function, values)

    method.__name__ = method.__qualname__ = function.name
    method.__doc__ = f"{function.summary[:1].upper()}{function.summary[1:]} ({', '.join(function.python_arguments)})."
    return method


for _function in contract.PYTHON_FUNCTIONS:
    setattr(CModel, _function.name, _method(_function))

_DOUBLES = ctypes.POINTER(ctypes.c_double)
_ROW_FN = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_double, _DOUBLES, _DOUBLES, _DOUBLES, _DOUBLES, ctypes.c_int)
_EVENT_FN = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_double, ctypes.c_int, ctypes.c_int, ctypes.POINTER(ctypes.c_double))


def _copied(values, n: int) -> list[float]:
    """n doubles the C runtime lends a callback, as a list of one's own (a slice: the cheapest copy)."""
    return values[:n] if n else []


def _pointer(array: numpy.ndarray) -> ctypes.c_void_p:
    return ctypes.c_void_p(array.ctypes.data)


_RESTYPES = {"void": None, "status": ctypes.c_int, "int": ctypes.c_int, "name": ctypes.c_char_p}
_ARGTYPES = {"time": ctypes.c_double, "event": ctypes.c_int, "index": ctypes.c_int}  # arrays: void pointers
_EXCEPTIONS = {"numpy.linalg.LinAlgError": numpy.linalg.LinAlgError, "ArithmeticError": ArithmeticError,
               "IndexError": IndexError}
_WHAT = {"x": "state", "p": "parameter vector", "modes": "modes", "u": "input vector"}


# ---- helpers --------------------------------------------------------------------------------


def _sizes(module: ModuleType) -> dict[str, int]:
    """The contract's counts, read from the generated Python module of the same model."""
    p = module.default_parameters()
    return {"states": len(module.STATE_NAMES), "inputs": len(module.INPUT_NAMES),
            "parameters": len(module.PARAMETER_NAMES), "modes": len(module.MODE_NAMES),
            "constants": len(module.CONSTANT_NAMES),
            "outputs": len(module.OUTPUT_NAMES), "events": len(module.EVENT_DIRECTIONS),
            "time_events": len(module.time_events(p)), "periodic_events": len(module.periodic_events(p))}


def _build_key(sources: dict[str, str], compiler: list[str], library_name: str | None = None) -> str:
    digest = hashlib.sha256()
    for part in [*compiler, *BUILD_FLAGS, *LINK_FLAGS, *([f"name={library_name}"] if library_name else [])]:
        digest.update(part.encode() + b"\0")
    for name in sorted(sources):
        digest.update(name.encode() + b"\0" + sources[name].encode("utf-8") + b"\0")
    return digest.hexdigest()[:32]


def _compile(compiler: list[str], sources: dict[str, str], c_files: list[str], work: Path, library: str) -> None:
    write_files(work, sources)
    command = [*compiler, *BUILD_FLAGS, "-o", library, *c_files, *LINK_FLAGS]
    result = subprocess.run(command, cwd=work, capture_output=True, text=True)
    if result.returncode != 0:
        raise BgcError([Diagnostic(f"the C compiler failed on {', '.join(c_files)} ({shlex.join(command)}):\n"
                                   f"{result.stderr.strip()}", None)])


def _files_of(system_or_dir, cache_dir) -> dict[str, str]:
    if isinstance(system_or_dir, OdeSystem):
        return compile_system(system_or_dir, "all")
    directory = Path(system_or_dir)
    if not directory.is_dir():
        raise BgcError([Diagnostic(f"{directory}: not a directory of generated code", None)])
    return {p.name: p.read_text(encoding="utf-8") for p in sorted(directory.iterdir())
            if p.suffix in (".py", ".c", ".h") and p.is_file()}


def _materialise(system_or_dir, files: dict[str, str], cache_dir) -> Path:
    """The directory holding ``files``: as given, or a content-addressed one in the cache."""
    if not isinstance(system_or_dir, OdeSystem):
        return Path(system_or_dir)
    digest = hashlib.sha256("\0".join(f"{n}\0{t}" for n, t in sorted(files.items())).encode()).hexdigest()[:32]
    directory = Path(cache_dir or cache_directory()) / "src" / digest
    write_files(directory, files)
    return directory


def _one(files: dict[str, str], suffix: str) -> str:
    names = [n for n in files if n.endswith(suffix)]
    if len(names) != 1:
        raise BgcError([Diagnostic(f"expected one generated {suffix} file, found {names or 'none'}", None)])
    return names[0]
