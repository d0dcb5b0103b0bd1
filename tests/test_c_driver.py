"""bgc compile --main: the standalone C simulation driver ``<model>_main.c``.

Each driver is rendered from ``models/<model>.bg``, built with the golden model C of
``generated/<model>/`` under ``-std=c99 -Wall -Wextra -Werror -pedantic -O2``, run, and its CSV
checked against scipy's ``solve_ivp`` (DOP853, rtol 1e-10, atol 1e-12) on the generated Python
module of the same directory, or against closed forms.

Tolerances and why:
- 1e-6 relative, driver vs scipy (shunt motor, buck converter): the driver runs at its default
  rtol 1e-8 / atol 1e-10, where Dormand-Prince 5(4)'s global error over these runs is a few
  times rtol (measured: 3e-9 on the shunt motor, 1e-10 on the buck converter), and the DOP853
  reference at 1e-10 is a hundred times tighter; 1e-6 leaves two orders of margin for other
  compilers and libm, while an event smeared instead of hit, a wrong tableau entry or a step
  taken across a PWM edge is off by far more.
- 1e-6 s on the clutch's locking instant t1 = 200/28 s (the brief's bound).  In the slip phase
  both speeds are linear in t, which Dormand-Prince integrates exactly and the dense output
  interpolates exactly, so the located root is in fact good to ~1e-12 s.
- 1e-9 relative on the clutch after locking (equal speeds, slope M1/(J1 + J2)): the solution is
  linear there too; only rounding (~1e-13) separates the two speeds or bends the slope.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import test_codegen_systems as systems
from scipy.integrate import solve_ivp

from bgc import cli
from bgc.build import load_backend
from bgc.codegen import compile_system
from bgc.pipeline import compile_file

ROOT = Path(__file__).resolve().parents[1]
MODELS = sorted(p.stem for p in (ROOT / "models").glob("*.bg"))
STRICT_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
RTOL = 1e-6  # driver vs scipy: see the module docstring
REFERENCE = dict(rtol=1e-10, atol=1e-12, method="DOP853")
TIMEOUT = 120  # s for one run of a driver; the slowest here takes well under a second

RELAY = """\
model relay "a relay whose braking force always pushes the velocity back through zero"
  param F = 1 [N] "braking force"
  param m = 1 [kg] "mass"
  param v0 = 1 [m/s] "initial velocity"
  mode b = 1 "sign of the braking force"
  I   mass = m
  1   j
  MTF sw: m = b
  Se  brake = F
  bond j -> mass
  bond j -> sw
  bond sw -> brake
  init mass.p = m * v0
  when crossing(mass.f): b = -b
  output v = mass.f [m/s] "velocity"
end
"""


def _compiler() -> str:
    compiler = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    assert compiler, "a C compiler is needed to build the simulation driver"
    return compiler


def _build(directory: Path, name: str, sources: dict[str, str]) -> Path:
    """Write ``sources`` into ``directory`` and link ``<name>.c`` and ``<name>_main.c`` strictly."""
    directory.mkdir(parents=True, exist_ok=True)
    for file_name, text in sources.items():
        (directory / file_name).write_text(text, encoding="utf-8")
    binary = directory / f"{name}_main"
    result = subprocess.run([_compiler(), *STRICT_FLAGS, "-o", str(binary), str(directory / f"{name}.c"),
                             str(directory / f"{name}_main.c"), "-lm"], capture_output=True, text=True)
    assert result.returncode == 0 and result.stderr == "", result.stderr
    return binary


def _driver_source(name: str) -> str:
    cwd = os.getcwd()
    os.chdir(ROOT)  # source paths are recorded as given: relative to the repository
    try:
        return compile_system(compile_file(f"models/{name}.bg"), "c", main=True)[f"{name}_main.c"]
    finally:
        os.chdir(cwd)


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    """name -> the built driver of ``models/<name>.bg`` against ``generated/<name>/``."""
    built: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name not in built:
            golden = ROOT / "generated" / name
            sources = {f"{name}{suffix}": (golden / f"{name}{suffix}").read_text(encoding="utf-8")
                       for suffix in (".c", ".h")}
            sources[f"{name}_main.c"] = _driver_source(name)
            built[name] = _build(tmp_path_factory.mktemp(name), name, sources)
        return built[name]

    return get


def _run(binary: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(binary), *args], capture_output=True, text=True, timeout=TIMEOUT)


def _table(stdout: str) -> tuple[list[str], np.ndarray]:
    """The column names (their units, ``omega [rad/s]``, taken off) and the rows of the driver's CSV."""
    lines = stdout.splitlines()
    rows = [[float(v) for v in line.split(",")] for line in lines[1:]]
    return [column.split(" [")[0] for column in lines[0].split(",")], np.array(rows)


def _simulate(binary: Path, *args: str) -> tuple[list[str], np.ndarray, str]:
    result = _run(binary, *args)
    assert result.returncode == 0, result.stderr
    names, data = _table(result.stdout)
    return names, data, result.stderr


def _column(names: list[str], data: np.ndarray, name: str) -> np.ndarray:
    return data[:, names.index(name)]


def _event_rows(names: list[str], data: np.ndarray) -> list[int]:
    """Indices i where rows i and i + 1 are the before/after pair of an event instant."""
    return [i for i in range(len(data) - 1) if data[i, 0] == data[i + 1, 0]]


def _python(name: str):
    return load_backend(ROOT / "generated" / name, "python")


def _segmented_reference(m, p, modes, x0, breaks):
    """solve_ivp from one break to the next, the time seen by rhs kept just inside each segment
    (a PWM edge or a step at the segment's end belongs to the next one), restarted at each break."""
    x, start = np.asarray(x0, dtype=float), 0.0
    for end in breaks:
        def rhs(t, y, p, modes, low=start + 1e-13, high=end - 1e-13):
            return m.rhs(min(max(t, low), high), y, [], p, modes)

        solution = solve_ivp(rhs, (start, end), x, args=(p, modes), **REFERENCE)
        assert solution.success, solution.message
        x, start = solution.y[:, -1], end
    return x


# ---- generation ---------------------------------------------------------------------------------


def test_driver_is_generated_only_when_asked():
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        system = compile_file("models/clutch.bg")
    finally:
        os.chdir(cwd)
    for target in ("c", "all"):
        plain = compile_system(system, target)
        with_main = compile_system(system, target, main=True)
        assert set(with_main) - set(plain) == {"clutch_main.c"}
        assert {name: with_main[name] for name in plain} == plain  # the model files do not change
    with pytest.raises(ValueError, match="the simulation driver"):
        compile_system(system, "python", main=True)


def test_driver_uses_only_the_standard_library_and_no_globals():
    source = _driver_source("clutch")
    includes = re.findall(r"^#include (\S+)", source, flags=re.MULTILINE)
    assert includes == ["<math.h>", "<stdio.h>", "<stdlib.h>", "<string.h>", '"clutch.h"']
    top_level = [line for line in source.splitlines()
                 if line and not line[0].isspace() and not line.startswith(("#", "/*", "{", "}"))]
    declarations = [line for line in top_level if "(" not in line]  # not a function
    assert declarations and all(line.startswith(("static const ", "typedef ")) for line in declarations), \
        declarations  # only constant tables and types at file scope: no globals
    assert "generated by bgc; do not edit; regenerate with `bgc compile --target c --main`" in source


def test_cli_compile_writes_the_driver_on_request(tmp_path, capsys):
    assert cli.main(["compile", str(ROOT / "models" / "clutch.bg"), "--target", "c", "--main",
                     "-o", str(tmp_path / "c")]) == 0
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == ["clutch.c", "clutch.h", "clutch_main.c"]
    assert cli.main(["compile", str(ROOT / "models" / "clutch.bg"), "-o", str(tmp_path / "all")]) == 0
    assert not (tmp_path / "all" / "clutch_main.c").exists()  # not without --main
    capsys.readouterr()
    assert cli.main(["compile", str(ROOT / "models" / "clutch.bg"), "--target", "python", "--main",
                     "-o", str(tmp_path / "py")]) == 2
    assert "--main writes the C simulation driver" in capsys.readouterr().err
    assert not (tmp_path / "py").exists()


@pytest.mark.parametrize("name", MODELS)
def test_every_model_builds_strictly_and_runs_with_the_defaults(name, driver):
    m = _python(name)
    names, data, _ = _simulate(driver(name))
    assert names == ["t", *m.STATE_NAMES, *m.OUTPUT_NAMES, *m.MODE_NAMES, *m.INPUT_NAMES]
    grid = np.delete(data[:, 0], [j for i in _event_rows(names, data) for j in (i, i + 1)])  # not the event rows
    np.testing.assert_allclose(grid, np.linspace(0.0, 10.0, 1001), rtol=0, atol=1e-12)  # t_end 10, dt t_end/1000
    assert data[-1, 0] == 10.0 and np.all(np.isfinite(data))


@pytest.mark.parametrize("name", ["shunt_motor", "clutch"])
def test_the_csv_header_gives_each_column_its_unit(name, driver):
    """The header is the Python module's names and units (modes have none), as ``bgc simulate --out`` writes it."""
    m = _python(name)
    result = _run(driver(name), "--t-end", "0.01")
    names = ("t", *m.STATE_NAMES, *m.OUTPUT_NAMES, *m.MODE_NAMES, *m.INPUT_NAMES)
    units = ("s", *m.STATE_UNITS, *m.OUTPUT_UNITS, *(None for _ in m.MODE_NAMES), *m.INPUT_UNITS)
    header = ",".join(f"{n} [{u}]" if u else n for n, u in zip(names, units, strict=True))
    assert result.stdout.splitlines()[0] == header
    if name == "shunt_motor":
        assert result.stdout.startswith("t [s],armature_L.p [V*s],flywheel.p [N*m*s],omega [rad/s],i_a [A],")


@pytest.mark.parametrize("name", systems.SYSTEMS)
def test_driver_builds_for_the_codegen_test_systems(name, tmp_path):
    """Linear and Newton blocks, a numeric Jacobian, no modes or events, and (bouncing) every kind
    of event: guards, at(t), either direction, time and periodic events."""
    system = systems.build(name)
    binary = _build(tmp_path, system.name, compile_system(system, "c", main=True))
    names, data, stats = _simulate(binary, "--t-end", "4", "--stats")
    assert np.all(np.isfinite(data)) and data[-1, 0] == 4.0
    if name == "bouncing":
        stuck = [i for i in _event_rows(names, data) if data[i + 1, names.index("stuck")] == 1]
        assert data[stuck[0], 0] == pytest.approx(3.0, abs=1e-12)  # when at(t_stop): t - t_stop is linear
        assert np.all(_column(names, data, "ball.v")[stuck[0] + 1:] == 0.0)


# ---- numerics against scipy and closed forms -----------------------------------------------------


def test_shunt_motor_matches_solve_ivp_before_and_after_the_load_step(driver):
    m = _python("shunt_motor")
    p, modes = m.default_parameters(), m.initial_modes()
    names, data, _ = _simulate(driver("shunt_motor"), "--t-end", "3", "--dt", "0.1")
    assert data[20, 0] == 2.0 and data[-1, 0] == 3.0
    for row, breaks in ((20, [2.0]), (-1, [2.5, 3.0])):  # t_step = 2.5 s is a time event
        t = data[row, 0]
        expected = m.outputs(t, _segmented_reference(m, p, modes, m.x0(p), breaks), [], p, modes)
        for output in ("i_a", "omega"):
            actual = _column(names, data, output)[row]
            assert actual == pytest.approx(expected[list(m.OUTPUT_NAMES).index(output)], rel=RTOL), (output, t)


def test_clutch_locks_when_the_speeds_meet(driver):
    names, data, _ = _simulate(driver("clutch"), "--t-end", "10", "--dt", "0.01")
    events = _event_rows(names, data)
    assert len(events) == 1
    before, after = events[0], events[0] + 1
    t1 = data[before, 0]
    assert t1 == pytest.approx(200.0 / 28.0, abs=1e-6)  # 200 + 10 t1 = 38 t1
    assert _column(names, data, "b")[before] == 1 and _column(names, data, "b")[after] == 0
    omega1, omega2 = _column(names, data, "omega1"), _column(names, data, "omega2")
    assert omega1[before] == pytest.approx(omega2[before], rel=1e-9)
    stuck = slice(after, None)
    np.testing.assert_allclose(omega1[stuck], omega2[stuck], rtol=1e-9)
    t = data[stuck, 0]
    slope = (omega1[stuck][-1] - omega1[stuck][1]) / (t[-1] - t[1])
    assert slope == pytest.approx(200.0 / (1.0 + 5.0), rel=1e-9)  # M1 / (J1 + J2) = 33.33 rad/s^2


def test_clutch_event_time_matches_solve_ivp_root_finding(driver):
    m = _python("clutch")
    p, modes = m.default_parameters(), m.initial_modes()

    def speeds_meet(t, x, u, p, modes):
        return m.events(t, x, u, p, modes)[0]

    speeds_meet.terminal, speeds_meet.direction = True, m.EVENT_DIRECTIONS[0]
    reference = solve_ivp(m.rhs, (0.0, 10.0), m.x0(p), args=([], p, modes), events=speeds_meet, **REFERENCE)
    names, data, _ = _simulate(driver("clutch"))
    (before,) = _event_rows(names, data)
    assert data[before, 0] == pytest.approx(reference.t_events[0][0], abs=1e-6)


def test_buck_converter_hits_every_pwm_edge_and_matches_segmented_solve_ivp(driver):
    m = _python("buck_converter")
    p, modes = m.default_parameters(), m.initial_modes()
    t_end = 0.0205
    edges = sorted({offset + k * period for period, offset in np.reshape(m.PERIODIC_EVENTS(p), (-1, 2))
                    for k in range(int(t_end / period) + 2) if 0.0 < offset + k * period < t_end})
    assert len(edges) == 40  # rising edges at k T (k = 1..20), falling at (k + 0.7) T (k = 0..19)
    names, data, stats = _simulate(driver("buck_converter"), "--t-end", repr(t_end), "--stats")
    assert f"breaks {len(edges) + 1}," in stats  # each edge and t_end ended a step exactly
    assert data[-1, 0] == t_end
    expected = m.outputs(t_end, _segmented_reference(m, p, modes, m.x0(p), edges + [t_end]), [], p, modes)
    actual = _column(names, data, "i_L")[-1]
    assert actual == pytest.approx(expected[list(m.OUTPUT_NAMES).index("i_L")], rel=RTOL)


def test_quarter_vehicle_sticks_and_slips_through_its_sliding_approaches(driver):
    """The strut's relative velocity approaches zero while sign(v) friction switches inside the
    steps: no step ends past zero, only its stages do; the driver must still find the stick
    events (CASES.md: breakaway at 0.00107 s, slip until ~1.43 s with two short stick
    intervals, then sticking).  Bounds: the chapter's three and two significant digits."""
    names, data, _ = _simulate(driver("quarter_vehicle"), "--t-end", "2")
    events = _event_rows(names, data)
    b = _column(names, data, "b")
    assert [(b[i], b[i + 1]) for i in events] == [(1, 0), (0, 1)] * 3  # slip, stick, slip, stick, slip, stick
    times = data[events, 0]
    assert times[0] == pytest.approx(0.00107, abs=5e-6)
    assert times[-1] == pytest.approx(1.43, abs=0.01)
    assert np.all(b[events[-1] + 1:] == 1)


# ---- the command line ----------------------------------------------------------------------------


def test_set_overrides_parameters(driver):
    binary = driver("clutch")
    names, data, _ = _simulate(binary, "--set", "M1=150", "J2=4", "--dt", "0.01")
    (before,) = _event_rows(names, data)
    assert data[before, 0] == pytest.approx(200.0 / 87.5, abs=1e-6)  # 200 - 40 t1 = 47.5 t1
    omega1 = _column(names, data, "omega1")
    assert (omega1[-1] - omega1[-2]) / (data[-1, 0] - data[-2, 0]) == pytest.approx(150.0 / 5.0, rel=1e-9)
    repeated = _run(binary, "--set", "M1=150", "--set", "J2=4", "--dt", "0.01")
    listed = _run(binary, "--set", "M1=150", "J2=4", "--dt", "0.01")
    assert repeated.returncode == 0 and repeated.stdout == listed.stdout


def test_unknown_parameter_and_bad_arguments_exit_2(driver):
    binary = driver("clutch")
    unknown = _run(binary, "--set", "nope=1")
    assert unknown.returncode == 2 and unknown.stdout == ""
    assert unknown.stderr == ("clutch_main: unknown parameter 'nope'; parameters: M1, M2, J1, J2, F_c, k, "
                              "omega10, omega20\n")
    for args in (["--set", "M1=fast"], ["--set", "M1"], ["--t-end", "-1"], ["--dt", "0"], ["--rtol"],
                 ["--frobnicate"]):
        result = _run(binary, *args)
        assert result.returncode == 2 and result.stdout == "" and result.stderr.startswith("clutch_main: "), args


def test_output_file_and_help(driver, tmp_path):
    binary = driver("clutch")
    target = tmp_path / "out.csv"
    written = _run(binary, "--t-end", "1", "-o", str(target))
    assert written.returncode == 0 and written.stdout == ""
    assert target.read_text() == _run(binary, "--t-end", "1").stdout
    help_text = _run(binary, "--help")
    assert help_text.returncode == 0 and help_text.stdout.startswith("usage: clutch_main [--t-end T]")
    assert "  k = 0.037999999999999999\n" in help_text.stdout


def test_chattering_stops_with_exit_code_3(tmp_path):
    model = tmp_path / "relay.bg"
    model.write_text(RELAY, encoding="utf-8")
    binary = _build(tmp_path / "relay", "relay", compile_system(compile_file(str(model)), "c", main=True))
    result = _run(binary, "--t-end", "2")
    assert result.returncode == 3
    assert re.fullmatch(r"relay_main: chattering: more than 100 events within 2e-09 s at t = 1\.0\d* s; "
                        r"the model switches modes without time passing\n", result.stderr), result.stderr
    names, data = _table(result.stdout)
    assert data[-1, 0] == pytest.approx(1.0, abs=1e-9)  # the rows up to the chattering are written


#: AddressSanitizer and UndefinedBehaviorSanitizer, every report fatal (exit 1 with the report on stderr)
SANITIZE = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g", "-O1"]


@pytest.mark.parametrize("name", MODELS)
def test_every_model_and_its_driver_run_clean_under_the_sanitizers(name, tmp_path):
    """The generated C and the driver (its integrator, event location and input tables are the
    runtime's and the FMU's too) of every chapter model, built with ASan and UBSan, simulate the
    first second with an input table where the model has inputs: no out-of-bounds access, no use
    of freed memory, no undefined arithmetic."""
    golden = ROOT / "generated" / name
    for suffix in (".c", ".h"):
        (tmp_path / f"{name}{suffix}").write_text((golden / f"{name}{suffix}").read_text(encoding="utf-8"))
    (tmp_path / f"{name}_main.c").write_text(_driver_source(name), encoding="utf-8")
    binary = tmp_path / f"{name}_sanitized"
    build = subprocess.run([_compiler(), "-std=c99", *SANITIZE, "-o", str(binary), str(tmp_path / f"{name}.c"),
                            str(tmp_path / f"{name}_main.c"), "-lm"], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    options = ["--t-end", "1", "--dt", "0.01"]
    inputs = list(_python(name).INPUT_NAMES)
    if inputs:  # a table of three rows for the first input: the interpolation and its breaks run too
        table = tmp_path / "input.csv"
        table.write_text("time,value\n0,0\n0.5,1e-3\n0.75,0\n", encoding="utf-8")
        options += ["--input", f"{inputs[0]}={table}"]
    for method in ("dopri5", "rodas4"):  # both integrators: rodas4's Jacobian, band LU and workspace too
        result = subprocess.run([str(binary), *options, "--method", method], capture_output=True, text=True,
                                timeout=TIMEOUT, env=dict(os.environ, ASAN_OPTIONS="detect_leaks=1",
                                                          UBSAN_OPTIONS="print_stacktrace=1"))
        assert result.returncode == 0, (method, result.stderr[-3000:])
        assert "runtime error" not in result.stderr and "AddressSanitizer" not in result.stderr
        assert result.stdout.count("\n") >= 101  # the header and a row every 0.01 s


STIFF_MSD = ROOT / "tests" / "models" / "stiff" / "stiff_msd.bg"


@pytest.fixture(scope="module")
def stiff_driver(tmp_path_factory) -> Path:
    """The driver of tests/models/stiff/stiff_msd.bg (eigenvalues -1 and -1e6), built strictly."""
    return _build(tmp_path_factory.mktemp("stiff_msd"), "stiff_msd",
                  compile_system(compile_file(str(STIFF_MSD)), "c", main=True))


def test_the_driver_integrates_a_stiff_model_with_rodas4(stiff_driver):
    """--method rodas4 within 5e-8 of the closed form at the default rtol 1e-8 (as through bgc.simulate,
    tests/test_stiff.py), in about 100 steps; dopri5 stops at its budget of 1e6 steps (exit 1)."""
    from test_stiff import M, closed_form

    names, data, stderr = _simulate(stiff_driver, "--t-end", "5", "--dt", "0.01", "--method", "rodas4", "--stats")
    q, p = closed_form(data[:, 0])
    assert np.abs(_column(names, data, "spring.q") - q).max() <= 5e-8
    assert np.abs(_column(names, data, "mass.p") / M - p / M).max() <= 5e-8
    steps = int(re.search(r"steps (\d+)", stderr).group(1))
    assert steps < 500
    result = _run(stiff_driver, "--t-end", "5")
    assert result.returncode == 1
    assert re.fullmatch(r"stiff_msd_main: dopri5 used up its budget of 1000000 steps at t = \S+ with steps of \S+ "
                        r"s: the model is too stiff for an explicit method .*; method rodas4 is implicit\n",
                        result.stderr), result.stderr
    assert _run(stiff_driver, "--t-end", "0.01", "--max-steps", "0").returncode == 0  # no budget


def test_the_driver_refuses_an_unknown_method_or_budget(stiff_driver):
    result = _run(stiff_driver, "--method", "radau5")
    assert (result.returncode, result.stderr) == (2, "stiff_msd_main: --method needs dopri5 or rodas4, got radau5\n")
    result = _run(stiff_driver, "--max-steps", "1.5")
    assert (result.returncode, result.stderr) == (2, "stiff_msd_main: --max-steps must be a whole number >= 0 "
                                                     "(0: no budget)\n")
    assert "--method M        the integrator: dopri5 or rodas4 (default dopri5)" in _run(stiff_driver, "--help").stdout
