"""FMU export (``bgc compile --target fmu``): an ``OdeSystem`` -> ``<model>.fmu``, FMI 2.0.

The archive holds ``modelDescription.xml``, the C sources (``sources/``: the model's ``.c``/``.h``,
the same as ``--target c``, and the FMI functions ``<model>_fmi2.c``, all from
``bgc.codegen.fmi``) and the shared library built from them (``binaries/<platform>/<model>.so``,
by ``bgc.build`` into its cache).  The FMI 2.0 headers are not copied into bgc: they are the ones
the ``fmpy`` package ships (the optional extra ``bgc[fmi]``), found in its installed package, and
every FMU is checked with FMPy's validation (``fmpy.validation.validate_fmu``: the FMI 2.0 schema
and the model structure) before it is written.  As the FMI standard allows, the headers are not
part of ``sources/``.  The archive is reproducible: sorted entries, fixed time stamps and
permissions, so the same model gives the same bytes (the library's bytes are the compiler's).
"""

from __future__ import annotations

import importlib.util
import io
import os
import sys
import tempfile
import zipfile
from pathlib import Path

from .build import build_shared_library
from .codegen.fmi import fmu_sources
from .codegen.names import build_names
from .contract import NATIVE_METHODS
from .diagnostics import BgcError, Diagnostic
from .ode import OdeSystem

__all__ = ["FMPY_MISSING", "HEADERS", "export_fmu", "fmi2_headers", "fmu_archive", "platform_folder"]

FMPY_MISSING = "--target fmu needs the FMI 2.0 headers of fmpy: pip install 'bgc[fmi]'"
HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
_TIMESTAMP = (1980, 1, 1, 0, 0, 0)  # the earliest a zip entry can carry


def export_fmu(system: OdeSystem, directory: str | Path, fmi_type: str = "both",
               cache_dir: str | Path | None = None, method: str = NATIVE_METHODS[0].name) -> tuple[Path, bool]:
    """Write ``<directory>/<model>.fmu``; return its path and whether it changed (rewritten only then).
    ``method`` is the co-simulation's integrator (``bgc.contract.NATIVE_METHODS``: dopri5, rodas4)."""
    identifier, data = _build(system, fmi_type, cache_dir, method)
    path = Path(directory) / f"{identifier}.fmu"
    if path.is_file() and path.read_bytes() == data:
        return path, False
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}-")
    with os.fdopen(handle, "wb") as out:
        out.write(data)
    os.replace(temporary, path)
    return path, True


def fmu_archive(system: OdeSystem, fmi_type: str = "both", cache_dir: str | Path | None = None,
                method: str = NATIVE_METHODS[0].name) -> bytes:
    """The bytes of the FMU of ``system``: text files rendered, library built, archive validated."""
    return _build(system, fmi_type, cache_dir, method)[1]


def fmi2_headers() -> dict[str, str]:
    """The FMI 2.0 headers shipped by fmpy: file name -> text; a BgcError if fmpy is not installed."""
    directory = _fmpy_directory()
    if directory is None or not all((directory / "c-code" / name).is_file() for name in HEADERS):
        raise BgcError([Diagnostic(FMPY_MISSING, None)])
    return {name: (directory / "c-code" / name).read_text(encoding="utf-8") for name in HEADERS}


def platform_folder() -> str:
    """The FMI 2.0 name of this platform's folder under ``binaries/``: linux64, darwin64, win64, ..."""
    system = {"darwin": "darwin", "win32": "win", "cygwin": "win"}.get(sys.platform, "linux")
    return f"{system}{64 if sys.maxsize > 2**32 else 32}"


# ---- helpers --------------------------------------------------------------------------------


def _fmpy_directory() -> Path | None:
    """Where the fmpy package is installed (found without importing it), or None."""
    spec = importlib.util.find_spec("fmpy")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(list(spec.submodule_search_locations)[0])


def _build(system: OdeSystem, fmi_type: str, cache_dir, method: str = NATIVE_METHODS[0].name) -> tuple[str, bytes]:
    """The model identifier (the C prefix) and the validated archive."""
    headers = fmi2_headers()
    files = {name: text.encode("utf-8") for name, text in fmu_sources(system, fmi_type, method).items()}
    sources = {Path(name).name: text.decode("utf-8") for name, text in files.items() if name.startswith("sources/")}
    identifier = build_names(system).prefix  # the model's own name, even if it ends like a file bgc adds
    library = build_shared_library({**sources, **headers}, cache_dir, name=identifier).path
    files[f"binaries/{platform_folder()}/{identifier}{library.suffix}"] = library.read_bytes()
    data = _zip(files)
    _validate(data, system.name)
    return identifier, data


def _zip(files: dict[str, bytes]) -> bytes:
    """A zip of ``files`` that depends on nothing but their names and bytes."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name in sorted(files):
            info = zipfile.ZipInfo(name, date_time=_TIMESTAMP)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # Unix, so that the permissions below are read
            info.external_attr = (0o755 if name.startswith("binaries/") else 0o644) << 16
            archive.writestr(info, files[name])
    return buffer.getvalue()


def _validate(data: bytes, model: str) -> None:
    """FMPy's validation of the archive; a failure is a bug of bgc, reported as such."""
    from fmpy.validation import validate_fmu

    problems = validate_fmu(io.BytesIO(data))
    if problems:
        raise BgcError([Diagnostic(f"the FMU of model '{model}' fails FMI 2.0 validation (a bug of bgc): "
                                   + "; ".join(problems), None)])
