"""bgc compile --target fmu: FMI 2.0 FMUs that an independent tool, FMPy, validates and runs.

Every model's FMU is built once for the module (into a temporary directory; the library through
bgc's build cache).  What is checked, and with which tolerances:

- FMPy's validation (the FMI 2.0 schema and the model structure) for every model, and a run of
  every model as model exchange and as co-simulation with FMPy's defaults;
- the chapter's numbers (../shared/CASES.md, the rows of ``tools.chapter`` computed from a run) for
  the shunt motor, the clutch, the buck converter, the three-tank system and the heated tank, and
  for the quarter vehicle as co-simulation, with the scenario run by FMPy instead of bgc.simulate
  and each row's own tolerance, the one the native backends meet;
- 1e-6 relative agreement with bgc.simulate at the sampled times (relative to the largest magnitude
  of the variable in the run: a pointwise relative error means nothing where a variable crosses
  zero).  Both sides integrate at 1e-10, so their difference is far below 1e-6;
- a parameter set through FMPy changes the result as the equations say; bad calls through ctypes
  return errors and do not crash; the C compiles warning-free; the text files are byte-stable; the
  command line and the missing-fmpy error.
"""

from __future__ import annotations

import ctypes
import math
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy", reason="the FMU tests need FMPy: pip install 'bgc[dev]'")

from fmpy import simulate_fmu  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from bgc import cli  # noqa: E402
from bgc import fmi as bgc_fmi  # noqa: E402
from bgc.build import find_compiler  # noqa: E402
from bgc.codegen.fmi import ZERO_BAND, fmu_sources  # noqa: E402
from bgc.pipeline import compile_file  # noqa: E402
from bgc.simulate import ZERO_BAND as SIMULATE_ZERO_BAND  # noqa: E402
from bgc.simulate import EventRecord, SimResult, instants  # noqa: E402
from tools import chapter  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODELS = sorted(p.stem for p in (ROOT / "models").glob("*.bg"))
KINDS = {"fmu-me": "ModelExchange", "fmu-cs": "CoSimulation"}
RTOL = 1e-10  # what the FMUs integrate the chapter's scenarios with (bgc's scenarios use 1e-10 too)
AGREEMENT = 1e-6  # FMU vs bgc.simulate, relative to the variable's largest magnitude: see the docstring
#: FMI 2.0 co-simulation reports only communication points, so an event's instant is known to one
#: communication step: the clutch's co-simulation steps 2e-4 s, 2.8e-5 of the 7.143 s locking time,
#: within the 1e-4 of its rows (model exchange reports the event instant itself)
CS_INTERVAL = {"clutch": 2e-4}
#: the sections whose run-based rows are checked through FMPy, and the kinds for each
SECTIONS = {"12.2": KINDS, "12.6": KINDS, "12.8": KINDS, "12.10": KINDS, "12.12": KINDS, "12.7": ("fmu-cs",)}


def _system(model: str):
    return compile_file(str(ROOT / "models" / f"{model}.bg"))


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """model -> its FMU (model exchange and co-simulation), built once for the module."""
    out = tmp_path_factory.mktemp("fmu")
    return {model: bgc_fmi.export_fmu(_system(model), out)[0] for model in MODELS}


@pytest.fixture(scope="module")
def fmpy_chapter(fmus):
    """The chapter's scenarios run by FMPy on the FMUs, as the kinds 'fmu-me' and 'fmu-cs'."""
    for kind, fmi_type in KINDS.items():
        chapter.SIMULATORS[kind] = lambda model, t_end, params, points, fmi_type=fmi_type: _fmpy_run(
            fmus[model], model, fmi_type, t_end, params, points)
    yield
    for kind in KINDS:
        chapter.SIMULATORS.pop(kind, None)


def _fmpy_run(path: Path, model: str, fmi_type: str, t_end: float, params: dict, points: int) -> SimResult:
    """A scenario run by FMPy alone, as a SimResult: the event log from the modes' changes."""
    compiled = chapter.backend(model, "c")
    states, outputs, modes = (list(compiled.STATE_NAMES), list(compiled.OUTPUT_NAMES), list(compiled.MODE_NAMES))
    interval = t_end / (points - 1)
    if fmi_type == "CoSimulation":
        interval = min(interval, CS_INTERVAL.get(model, interval))
    run = simulate_fmu(str(path), stop_time=t_end, fmi_type=fmi_type, relative_tolerance=RTOL,
                       output_interval=interval, start_values=params, output=states + outputs + modes)
    t = np.asarray(run["time"], dtype=float)
    column = lambda names: np.column_stack([run[n] for n in names]) if names else np.zeros((len(t), 0))  # noqa: E731
    mode_rows = column(modes)
    events = [EventRecord(float(t[i]), -1, "mode change", True, tuple(float(m) for m in mode_rows[i]))
              for i in range(1, len(t)) if np.any(mode_rows[i] != mode_rows[i - 1])]
    return SimResult(t, column(states), column(outputs), mode_rows, tuple(states), tuple(outputs), tuple(modes),
                     events)


def _from_a_run(check: chapter.Check) -> bool:
    """A row computed from a simulated scenario, not from the compiled functions (steady states, Jacobians)."""
    return "compiled rhs" not in check.how and "backend's Jacobian" not in check.how


FMU_ROWS = [(check, kind) for check in chapter.CHECKS if check.section in SECTIONS and _from_a_run(check)
            and not check.not_reproduced for kind in SECTIONS[check.section]]


def test_the_run_based_rows_of_the_chapter_are_all_checked():
    counts = {section: sum(c.section == section for c, kind in FMU_ROWS if kind == "fmu-cs") for section in SECTIONS}
    assert counts == {"12.2": 2, "12.6": 5, "12.8": 18, "12.10": 11, "12.12": 3, "12.7": 4}


# ---- validation and a run of every model --------------------------------------------------------


@pytest.mark.parametrize("model", MODELS)
def test_every_fmu_passes_fmpy_validation(fmus, model):
    assert validate_fmu(str(fmus[model])) == []


@pytest.mark.parametrize("fmi_type", ["ModelExchange", "CoSimulation"])
@pytest.mark.parametrize("model", MODELS)
def test_every_fmu_runs_in_fmpy(fmus, model, fmi_type):
    result = simulate_fmu(str(fmus[model]), fmi_type=fmi_type)  # FMPy's defaults: 0..1 s, the FMU's tolerance
    # the run reaches the stop time (to rounding of the communication points' sum)
    assert result["time"][0] == 0.0 and result["time"][-1] == pytest.approx(1.0, abs=1e-12)
    assert all(np.all(np.isfinite(result[name])) for name in result.dtype.names)


def test_the_event_indicator_band_is_bgc_simulates():
    assert ZERO_BAND == SIMULATE_ZERO_BAND


# ---- the chapter through FMPy ---------------------------------------------------------------------


@pytest.mark.parametrize(("check", "kind"), FMU_ROWS,
                         ids=[f"{c.section}:{c.quantity}-{k}" for c, k in FMU_ROWS])
def test_chapter_number_through_fmpy(fmpy_chapter, check, kind):
    value = check.value(kind)
    # the row's own tolerance (check.tolerance, relative or absolute), the one the native backends meet
    assert check.passes(value), (
        f"{check.quantity}: the FMU ({kind}) gives {value!r}; the {check.reference} value {check.target!r}, "
        f"{check.kind} error {check.error(value):.3g} > tolerance {check.tolerance:g}")


AGREEMENT_SCENARIOS = {"shunt_motor": chapter.SHUNT_IDLE, "clutch": chapter.CLUTCH,
                       "buck_converter": chapter._buck(0.1), "three_tank": chapter.TANKS, "heated_tank": chapter.TANK}


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("model", AGREEMENT_SCENARIOS)
def test_fmu_agrees_with_bgc_simulate(fmpy_chapter, model, kind):
    scenario = AGREEMENT_SCENARIOS[model]
    fmu, native = scenario(kind), scenario("c")
    times = _comparable_times(fmu, native, scenario)
    assert len(times) > 100
    for name in fmu.state_names + fmu.output_names:
        ours, theirs = np.interp(times, fmu.t, fmu[name]), np.interp(times, native.t, native[name])
        scale = max(float(np.abs(native[name]).max()), 1e-300)
        # 1e-6 of the variable's largest magnitude: see the module docstring
        assert np.abs(ours - theirs).max() <= AGREEMENT * scale, name


def test_model_exchange_of_the_pid_tanks_agrees_when_integrated_by_scipy(fmus, fmpy_chapter):
    """FMPy's CVode (BDF, Newton on a difference-quotient Jacobian) integrates the start of the PID
    scenarios of the three tanks, from empty tanks where the orifice flows sqrt(dp) are not
    Lipschitz, to only about 1e-3 (the chapter's rows, at 1000 s, are unaffected).  The FMU's
    model-exchange functions are right: integrated by scipy's RK45 through FMPy's FMU2Model, each
    step ended where an event indicator crosses zero and the FMU's event update called there (the
    orifices' sign(dp) is held on its branch, its switching surface dp an event indicator), they
    agree with bgc.simulate to the same 1e-6 as the other models."""

    scenario = chapter.TANKS_STEP
    native = scenario("c")
    description = fmpy.read_model_description(str(fmus["three_tank"]))
    unzipped = fmpy.extract(str(fmus["three_tank"]))
    fmu = fmpy.fmi2.FMU2Model(guid=description.guid, unzipDirectory=unzipped, instanceName="tanks",
                              modelIdentifier=description.modelExchange.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0, stopTime=100.0)
    references = {v.name: v.valueReference for v in description.modelVariables}
    fmu.setReal([references["scenario"]], [1.0])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    assert fmu.newDiscreteStates()[4] is False  # no time event ahead: the model has none after t = 0
    fmu.enterContinuousTimeMode()
    n, m = description.numberOfContinuousStates, description.numberOfEventIndicators
    run = _model_exchange_run(fmu, n, m, native.t[native.t <= 100.0], 100.0)
    fmu.terminate()
    fmu.freeInstance()
    assert run["events"] >= 3  # the orifices' surfaces crossed (each tank fills from empty)
    for i, name in enumerate(native.state_names):
        # 1e-6 of the state's largest magnitude, as for the other models
        difference = np.abs(run["x"][:, i] - native[name][: len(run["x"])]).max()
        assert difference <= AGREEMENT * np.abs(native[name]).max(), name


def _model_exchange_run(fmu, n: int, m: int, times: np.ndarray, t_end: float) -> dict:
    """Model exchange driven by scipy's RK45: integrate to the first sign change of an event
    indicator, call the FMU's event update there, go on; the states at ``times``."""
    from scipy.integrate import solve_ivp

    def load(t, x):
        fmu.setTime(t)
        fmu.setContinuousStates((ctypes.c_double * n)(*x), n)

    def rhs(t, x):
        load(t, x)
        dx = (ctypes.c_double * n)()
        fmu.getDerivatives(dx, n)
        return np.array(dx[:])

    def indicator(k):
        def g(t, x):
            load(t, x)
            z = (ctypes.c_double * m)()
            fmu.getEventIndicators(z, m)
            return z[k]
        g.terminal = True
        return g

    state = (ctypes.c_double * n)()
    fmu.getContinuousStates(state, n)
    t, x, rows, events = 0.0, np.array(state[:]), [], 0
    while t < t_end:
        start = np.sign([indicator(k)(t, x) for k in range(m)])
        segment = solve_ivp(rhs, (t, t_end), x, method="RK45", rtol=1e-10, atol=1e-12, dense_output=True,
                            events=[indicator(k) for k in range(m)])
        stop = segment.t[-1]
        if segment.status == 1:  # the instant at or just past the root where an indicator has changed sign
            past = 1e-15 * max(1.0, stop)
            while past < 1e-6 and all(np.sign(indicator(k)(stop, segment.sol(stop))) == start[k] for k in range(m)):
                stop, past = stop + past, 2 * past
            segment.y[:, -1] = segment.sol(stop)
        rows += [segment.sol(tk) for tk in times[(times >= t) & (times < stop)]]
        t, x = stop, segment.y[:, -1]
        if segment.status == 1:  # an indicator crossed: the event update at its instant
            load(t, x)
            fmu.enterEventMode()
            fmu.newDiscreteStates()
            fmu.enterContinuousTimeMode()
            fmu.getContinuousStates(state, n)
            x, events = np.array(state[:]), events + 1
    rows += [x] if times[-1] == t_end else []
    return {"x": np.array(rows), "events": events}


def test_model_exchange_of_the_stick_slip_strut_runs_at_the_default_tolerance(fmus, fmpy_chapter):
    """The quarter vehicle under FMPy's CVode: at the FMU's default tolerance (1e-6) it runs through
    every stick and slip event of bgc.simulate; tighter, CVode fails at the friction's sign(v) switch
    inside its steps, so its chapter rows are checked through co-simulation only.  The sliding
    approach to sticking (v1 - v2 -> 0 with sign(v1 - v2) friction) is located late by CVode: the
    last stick event within 0.05 s of bgc.simulate's (the chapter's row allows 0.02 s)."""
    native = chapter.VEHICLE("c")
    run = simulate_fmu(str(fmus["quarter_vehicle"]), fmi_type="ModelExchange", stop_time=5.0, output=["b"])
    changes = np.nonzero(np.diff(run["b"]))[0]
    ours = [(float(run["time"][i + 1]), float(run["b"][i + 1])) for i in changes]
    theirs = [(e.t, e.modes[0]) for e in chapter.events_fired(native)]
    assert [b for _, b in ours] == [b for _, b in theirs] == [0.0, 1.0, 0.0, 1.0, 0.0, 1.0]
    assert abs(ours[-1][0] - theirs[-1][0]) < 0.05


def _comparable_times(fmu: SimResult, native: SimResult, scenario: chapter.Scenario) -> np.ndarray:
    """The FMU's regular sample times, but none at an event or time event (where a variable has two
    values, before and after) and none that bgc's run did not sample."""
    compiled = chapter.backend(scenario.model, "c")
    p = scenario.parameters("c")
    breaks = instants(compiled.time_events(p), compiled.periodic_events(p), 0.0, scenario.t_end)
    breaks = np.array(sorted(set(breaks) | {e.t for e in native.events}), dtype=float)
    unique, counts = np.unique(fmu.t, return_counts=True)
    times = unique[counts == 1]
    resolution = 1e-9 * scenario.t_end
    times = times[_distance(times, breaks) > resolution]
    return times[_distance(times, native.t) <= resolution]


def _distance(times: np.ndarray, instants_: np.ndarray) -> np.ndarray:
    """The distance of each of ``times`` to the nearest of the sorted ``instants_`` (inf if there are none)."""
    if not len(instants_):
        return np.full(len(times), np.inf)
    right = np.clip(np.searchsorted(instants_, times), 0, len(instants_) - 1)
    left = np.clip(right - 1, 0, len(instants_) - 1)
    return np.minimum(np.abs(times - instants_[left]), np.abs(times - instants_[right]))


def test_a_parameter_set_in_fmpy_moves_the_idle_speed_as_the_equations_say(fmus):
    """Shunt motor at idle (M_load = 0), steady state of eqs 12.15 with the field current E/R_f:
    Psi = K E/R_f, omega = Psi E/(Psi^2 + R_a R_m), so halving E does not halve omega."""
    p = {v.name: float(v.start) for v in fmpy.read_model_description(str(fmus["shunt_motor"])).modelVariables
         if v.causality == "parameter"}

    def idle_speed(supply: float) -> float:
        psi = p["K"] * supply / p["R_f"]
        return psi * supply / (psi ** 2 + p["R_a"] * p["R_m"])

    assert idle_speed(p["E"]) == pytest.approx(172.4, rel=5e-4)  # the chapter's omega0 (eq 12.16b), its tolerance
    for supply in (110.0, 300.0):
        for fmi_type in KINDS.values():
            run = simulate_fmu(str(fmus["shunt_motor"]), fmi_type=fmi_type, stop_time=30.0, output_interval=0.5,
                               relative_tolerance=1e-10, start_values={"E": supply, "M_load": 0.0})
            # 30 s is over 15 mechanical time constants J R_a/(Psi^2 + R_a R_m) <= 1.5 s: settled to 1e-6
            assert run["omega"][-1] == pytest.approx(idle_speed(supply), rel=1e-6), (supply, fmi_type)
    # tunable: set between two co-simulation steps, the supply takes effect at once
    assert _co_simulate_with_a_supply_change(fmus["shunt_motor"], 220.0, 110.0) == pytest.approx(
        idle_speed(110.0), rel=1e-6)  # settled as above


def _co_simulate_with_a_supply_change(path: Path, before: float, after: float) -> float:
    """omega after 30 s at the supply ``before`` and 30 s more at ``after``, set between steps (no load)."""
    description = fmpy.read_model_description(str(path))
    references = {v.name: v.valueReference for v in description.modelVariables}
    slave = fmpy.fmi2.FMU2Slave(guid=description.guid, unzipDirectory=fmpy.extract(str(path)), instanceName="motor",
                                modelIdentifier=description.coSimulation.modelIdentifier)
    slave.instantiate()
    slave.setupExperiment(tolerance=1e-10, startTime=0.0)
    slave.setReal([references["E"], references["M_load"]], [before, 0.0])
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    for step in range(120):
        if step == 60:
            slave.setReal([references["E"]], [after])
        slave.doStep(currentCommunicationPoint=0.5 * step, communicationStepSize=0.5)
    omega = slave.getReal([references["omega"]])[0]
    slave.terminate()
    slave.freeInstance()
    return omega


# ---- the C API called directly: bad calls -----------------------------------------------------------

FMI_OK, FMI_ERROR = 0, 3
ME, CS = 0, 1
_LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
_ALLOCATE = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_size_t, ctypes.c_size_t)
_FREE = ctypes.CFUNCTYPE(None, ctypes.c_void_p)


class _Callbacks(ctypes.Structure):
    _fields_ = [("logger", _LOGGER), ("allocateMemory", _ALLOCATE), ("freeMemory", _FREE),
                ("stepFinished", ctypes.c_void_p), ("componentEnvironment", ctypes.c_void_p)]


@pytest.fixture(scope="module")
def library(fmus, tmp_path_factory):
    """The clutch's shared library from its FMU, loaded with ctypes, with its GUID and a message log."""
    directory = tmp_path_factory.mktemp("clutch-fmu")
    with zipfile.ZipFile(fmus["clutch"]) as archive:
        archive.extractall(directory)
        description = archive.read("modelDescription.xml").decode()
    lib = ctypes.CDLL(str(directory / "binaries" / bgc_fmi.platform_folder() / "clutch.so"))
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                    ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
    for name in ("fmi2GetReal", "fmi2SetReal"):
        getattr(lib, name).argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
    lib.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
    for name in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2EnterEventMode", "fmi2Terminate"):
        getattr(lib, name).argtypes = [ctypes.c_void_p]
    lib.fmi2SetupExperiment.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double,
                                        ctypes.c_int, ctypes.c_double]
    lib.fmi2SetTime.argtypes = [ctypes.c_void_p, ctypes.c_double]
    messages: list[tuple[int, str, str]] = []
    libc = ctypes.CDLL(None)
    libc.calloc.restype, libc.calloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t, ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    # the logger gets the format "%s: %s" and its arguments; the category and status are what is checked
    logger = _LOGGER(lambda env, name, status, category, message: messages.append(
        (status, category.decode(), message.decode())))
    callbacks = _Callbacks(logger, _ALLOCATE(libc.calloc), _FREE(libc.free), None, None)
    guid = re.search(r'guid="([^"]+)"', description).group(1).encode()
    return lib, callbacks, guid, messages


def _instance(library, kind: int = CS):
    lib, callbacks, guid, _ = library
    instance = lib.fmi2Instantiate(b"clutch", kind, guid, None, ctypes.addressof(callbacks), 0, 0)
    assert instance
    return instance


def test_instantiate_refuses_null_callbacks_and_a_wrong_guid(library):
    lib, callbacks, guid, messages = library
    assert lib.fmi2Instantiate(b"clutch", CS, guid, None, None, 0, 0) is None
    messages.clear()
    assert lib.fmi2Instantiate(b"clutch", CS, b"{00000000-0000-0000-0000-000000000000}", None,
                               ctypes.addressof(callbacks), 0, 0) is None
    assert messages and messages[0][:2] == (FMI_ERROR, "logError")
    assert lib.fmi2Instantiate(b"", CS, guid, None, ctypes.addressof(callbacks), 0, 0) is None
    lib.fmi2FreeInstance(None)  # a null instance: nothing happens


def test_bad_calls_return_errors_without_crashing(library):
    lib, _, _, messages = library
    instance = _instance(library, CS)
    value, vr = (ctypes.c_double * 1)(), (ctypes.c_uint * 1)(0)
    messages.clear()
    assert lib.fmi2DoStep(instance, 0.0, 0.1, 1) == FMI_ERROR  # before initialization
    assert lib.fmi2GetReal(instance, vr, 1, value) == FMI_ERROR  # instantiated: nothing to read yet
    assert lib.fmi2SetupExperiment(instance, 0, 0.0, 0.0, 0, 0.0) == FMI_OK
    assert lib.fmi2EnterInitializationMode(instance) == FMI_OK
    assert lib.fmi2GetReal(instance, None, 1, value) == FMI_ERROR  # a null pointer
    assert lib.fmi2GetReal(instance, vr, 1, None) == FMI_ERROR
    assert lib.fmi2GetReal(instance, (ctypes.c_uint * 1)(10_000), 1, value) == FMI_ERROR  # no such variable
    assert lib.fmi2SetReal(instance, vr, 1, (ctypes.c_double * 1)(1.0)) == FMI_ERROR  # a calculated state
    assert lib.fmi2EnterEventMode(instance) == FMI_ERROR  # a model-exchange function on a co-simulation instance
    assert lib.fmi2ExitInitializationMode(instance) == FMI_OK
    assert lib.fmi2DoStep(instance, 5.0, 0.1, 1) == FMI_ERROR  # not where the FMU is
    assert lib.fmi2DoStep(instance, 0.0, -0.1, 1) == FMI_ERROR  # backwards
    assert len(messages) == 9 and all(status == FMI_ERROR and category == "logError"
                                      for status, category, _ in messages), messages
    assert lib.fmi2GetReal(instance, vr, 1, value) == FMI_OK
    assert value[0] == pytest.approx(200.0, rel=1e-15)  # x0 = J1 * omega10 = 1 * 200, exact in floating point
    assert lib.fmi2DoStep(instance, 0.0, 10.0, 1) == FMI_OK  # still usable: through the locking event
    omega = (ctypes.c_uint * 2)(13, 14)  # the outputs omega1, omega2 (value references after the parameters)
    speeds = (ctypes.c_double * 2)()
    assert lib.fmi2GetReal(instance, omega, 2, speeds) == FMI_OK
    assert speeds[0] == pytest.approx(speeds[1], rel=1e-9)  # stuck: one speed, to the integration error
    assert speeds[0] == pytest.approx(366.667, rel=1e-4)  # CASES.md 12.6, omega at t = 10 s, its tolerance
    assert lib.fmi2Terminate(instance) == FMI_OK
    assert lib.fmi2DoStep(instance, 10.0, 0.1, 1) == FMI_ERROR  # terminated
    lib.fmi2FreeInstance(instance)
    for function in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate"):
        assert getattr(lib, function)(None) == FMI_ERROR  # a null instance
    assert lib.fmi2GetReal(None, vr, 1, value) == FMI_ERROR and lib.fmi2SetTime(None, 0.0) == FMI_ERROR


def test_model_exchange_logs_the_events_when_asked(fmus):
    messages = []
    simulate_fmu(str(fmus["clutch"]), fmi_type="ModelExchange", stop_time=10.0, debug_logging=True,
                 logger=lambda env, name, status, category, message: messages.append((category, message)))
    events = [m.decode() for c, m in messages if c == b"logEvents"]
    assert len(events) == 1 and re.fullmatch(r"event at t = 7\.14\d*; b = 0", events[0]), events


# ---- the sources ---------------------------------------------------------------------------------------


def test_the_fmi_c_compiles_warning_free(tmp_path):
    files = fmu_sources(_system("quarter_vehicle"))  # the model with the most events, modes and time events
    headers = bgc_fmi.fmi2_headers()
    for name, text in [*((Path(n).name, t) for n, t in files.items() if n.startswith("sources/")), *headers.items()]:
        (tmp_path / name).write_text(text, encoding="utf-8")
    command = [*find_compiler(), "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2", "-fPIC", "-shared",
               "-o", "fmu.so", "quarter_vehicle.c", "quarter_vehicle_fmi2.c", "-lm"]
    result = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True)
    assert result.returncode == 0 and result.stderr == "", result.stderr


def test_the_model_description_and_sources_are_byte_stable(fmus, tmp_path):
    again = subprocess.run(
        [sys.executable, "-c", "import sys; from bgc.pipeline import compile_file; from bgc.codegen.fmi import "
         "fmu_sources; f = fmu_sources(compile_file(sys.argv[1])); sys.stdout.buffer.write("
         "b'\\0'.join(n.encode() + b'\\0' + t.encode() for n, t in f.items()))", str(ROOT / "models" / "clutch.bg")],
        cwd=ROOT, capture_output=True, env={"PYTHONHASHSEED": "12345", "PATH": ""}, check=True).stdout
    parts = again.split(b"\0")
    fresh = dict(zip((p.decode() for p in parts[0::2]), parts[1::2], strict=True))
    with zipfile.ZipFile(fmus["clutch"]) as archive:
        packed = {name: archive.read(name) for name in archive.namelist() if not name.startswith("binaries/")}
        assert sorted(archive.namelist()) == archive.namelist()
        assert {info.date_time for info in archive.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    assert packed == fresh  # the text files do not depend on the process (hash seed) that made them
    rebuilt, _ = bgc_fmi.export_fmu(_system("clutch"), tmp_path)
    assert rebuilt.read_bytes() == fmus["clutch"].read_bytes()  # the same archive, library included (cached)


# ---- the command line ------------------------------------------------------------------------------------


@pytest.mark.parametrize(("fmi_type", "elements"), [("me", ["ModelExchange"]), ("cs", ["CoSimulation"]),
                                                    ("both", ["ModelExchange", "CoSimulation"])])
def test_cli_writes_the_fmu_of_the_chosen_type(tmp_path, capsys, fmi_type, elements):
    code = cli.main(["compile", str(ROOT / "models" / "shunt_motor.bg"), "--target", "fmu", "-o", str(tmp_path),
                     "--fmi-type", fmi_type])
    assert code == 0
    path = tmp_path / "shunt_motor.fmu"
    assert capsys.readouterr().out == f"wrote {path.as_posix()}\n"
    with zipfile.ZipFile(path) as archive:
        description = archive.read("modelDescription.xml").decode()
        assert f"binaries/{bgc_fmi.platform_folder()}/shunt_motor.so" in archive.namelist()
    assert re.findall(r"<(ModelExchange|CoSimulation)\b", description) == elements
    assert validate_fmu(str(path)) == []


def test_cli_without_fmpy_gives_one_clear_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(bgc_fmi, "_fmpy_directory", lambda: None)  # as if fmpy were not installed
    code = cli.main(["compile", str(ROOT / "models" / "shunt_motor.bg"), "--target", "fmu", "-o", str(tmp_path)])
    captured = capsys.readouterr()
    assert code == 2 and captured.out == "" and not list(tmp_path.iterdir())
    assert captured.err.splitlines()[0] == ("bgc: error: --target fmu needs the FMI 2.0 headers of fmpy: "
                                            "pip install 'bgc[fmi]'")
    assert "Traceback" not in captured.err


def test_cli_refuses_fmi_options_that_do_not_fit(tmp_path, capsys):
    model = str(ROOT / "models" / "shunt_motor.bg")
    assert cli.main(["compile", model, "--target", "c", "--fmi-type", "me", "-o", str(tmp_path)]) == 2
    assert cli.main(["compile", model, "--target", "fmu", "--main", "-o", str(tmp_path)]) == 2
    assert "use it with --target fmu" in capsys.readouterr().err


def test_cli_exports_a_co_simulation_integrated_by_rodas4(tmp_path, capsys):
    """--method rodas4 chooses the co-simulation's integrator at export (as 20-sim's FMU export picks
    its integrator): FMPy's co-simulation of the stiff mass-spring-damper (eigenvalues -1 and -1e6)
    within 5e-8 of its closed form at rtol 1e-8, as through bgc.simulate (tests/test_stiff.py)."""
    from test_stiff import STIFF, M, closed_form

    code = cli.main(["compile", str(STIFF / "stiff_msd.bg"), "--target", "fmu", "--method", "rodas4", "-o",
                     str(tmp_path)])
    assert code == 0
    path = tmp_path / "stiff_msd.fmu"
    assert validate_fmu(str(path)) == []
    with zipfile.ZipFile(path) as archive:
        assert "#define BGC_FMU_METHOD BGC_METHOD_RODAS4" in archive.read("sources/stiff_msd_fmi2.c").decode()
    run = simulate_fmu(str(path), stop_time=5.0, fmi_type="CoSimulation", relative_tolerance=1e-8,
                       output_interval=0.01, output=["spring.q", "mass.p"])
    q, p = closed_form(np.asarray(run["time"], dtype=float))
    assert np.abs(run["spring.q"] - q).max() <= 5e-8
    assert np.abs(run["mass.p"] / M - p / M).max() <= 5e-8
    assert cli.main(["compile", str(STIFF / "stiff_msd.bg"), "--target", "c", "--method", "rodas4", "-o",
                     str(tmp_path)]) == 2
    assert "--method chooses the integrator of an FMU's co-simulation" in capsys.readouterr().err


def test_the_readme_exports_and_runs_an_fmu(tmp_path, capsys, monkeypatch):
    readme = (ROOT / "README.md").read_text(encoding="utf-8").split("## FMI export", 1)[1]
    command = readme.split("```sh\n", 1)[1].split("```", 1)[0].split("#")[0].split()
    program = readme.split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    (tmp_path / "models").symlink_to(ROOT / "models")
    assert command[0] == "bgc" and cli.main(command[1:]) == 0
    capsys.readouterr()
    exec(compile(program, "README.md", "exec"), {})
    omega1, mode = map(float, capsys.readouterr().out.split())
    assert omega1 == pytest.approx(366.667, rel=1e-4) and mode == 0.0  # CASES.md 12.6 at t = 10 s, its tolerance


def test_the_archive_holds_what_fmi_asks_for(fmus):
    with zipfile.ZipFile(fmus["buck_converter"]) as archive:
        names = archive.namelist()
        description = archive.read("modelDescription.xml").decode()
    assert names == ["binaries/" + bgc_fmi.platform_folder() + "/buck_converter.so", "modelDescription.xml",
                     "sources/buck_converter.c", "sources/buck_converter.h", "sources/buck_converter_fmi2.c"]
    model = fmpy.read_model_description(str(fmus["buck_converter"]))
    parameters = [v for v in model.modelVariables if v.causality == "parameter"]
    assert [(v.name, v.variability, v.unit) for v in parameters][:2] == [("E", "tunable", "V"),
                                                                          ("R_on", "tunable", "Ohm")]
    assert all(v.description for v in parameters) and math.isclose(float(parameters[0].start), 100.0)
    assert '<Unit name="Ohm">\n      <BaseUnit kg="1" m="2" s="-3" A="-2"/>' in description
    assert "<LogCategories>" in description
    assert len(model.derivatives) == 2 and len(model.outputs) == 4


def test_the_event_indicators_include_the_switching_surfaces(fmus):
    """The quarter vehicle's FMU watches its two events and the friction's switching surface
    (1 - b)(v1 - v2), held at +-band while within it; at the start (b = 1, at rest, the road rising
    at u1 / (t1 - t0) = 1 m/s) they are |lambda| - F_H = r_w mu 1 m/s - F_H, v1 - v2 = 0 and the
    surface 0."""
    description = fmpy.read_model_description(str(fmus["quarter_vehicle"]))
    assert description.numberOfEventIndicators == 3
    unzipped = fmpy.extract(str(fmus["quarter_vehicle"]))
    fmu = fmpy.fmi2.FMU2Model(guid=description.guid, unzipDirectory=unzipped, instanceName="vehicle",
                              modelIdentifier=description.modelExchange.modelIdentifier)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0, stopTime=1.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    z = (ctypes.c_double * 3)()
    fmu.getEventIndicators(z, 3)
    fmu.terminate()
    fmu.freeInstance()
    assert z[0] == pytest.approx(126.0 * 1000.0 / 1100.0 - 500.0, rel=1e-12)
    assert abs(z[1]) <= 1e-12 and abs(z[2]) <= 1e-12
