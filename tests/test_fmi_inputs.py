"""FMU inputs, FMU states and directional derivatives, checked through FMPy.

- The RC circuit (tests/models/rc_input.bg, tau = 1 s): FMPy drives its input u with a step from
  0 to 2 at t = 1 s (an input event FMPy stops at), so v(2) = 2 (1 - e^-1) exactly; model exchange
  integrates with FMPy's CVode at rtol 1e-10 (1e-7 relative is far above its error), co-simulation
  with bgc's Dormand-Prince at the same tolerance.  In co-simulation FMPy holds an input over each
  communication step (canInterpolateInputs is false), so a ramp gives the response to the held
  samples, v_{k+1} = u_k + (v_k - u_k) e^-h, which the FMU meets to 1e-9.
- Directional derivatives: the FMU's against the C backend's A, B, C, D at the same point, to
  1e-12 (the same generated functions, only the products by the seeds differ in rounding).
- FMU states: a state got, the run continued, the state set back (or serialised and read back)
  and the same run repeated gives the same numbers bit for bit.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy", reason="the FMU tests need FMPy: pip install 'bgc[dev]'")

from fmpy import simulate_fmu  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

import bgc  # noqa: E402
from bgc import fmi as bgc_fmi  # noqa: E402
from bgc.build import load_backend  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RC = ROOT / "tests" / "models" / "rc_input.bg"
KINDS = ("ModelExchange", "CoSimulation")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("fmu")
    paths = {"rc_input": RC, "inverted_pendulum": ROOT / "models" / "inverted_pendulum.bg",
             "shunt_motor": ROOT / "models" / "shunt_motor.bg"}
    return {name: bgc_fmi.export_fmu(bgc.compile_model(str(path)), out)[0] for name, path in paths.items()}


def _signal(rows) -> np.ndarray:
    return np.array(rows, dtype=[("time", float), ("u", float)])


def test_inputs_are_input_variables_with_their_defaults_as_start(fmus):
    assert validate_fmu(str(fmus["rc_input"])) == []
    description = fmpy.read_model_description(str(fmus["rc_input"]))
    (u,) = [v for v in description.modelVariables if v.causality == "input"]
    assert (u.name, u.variability, float(u.start), u.unit) == ("u", "continuous", 1.0, "V")
    derivative = description.derivatives[0]
    assert {d.name for d in derivative.dependencies} == {"capacitor.q", "u"}  # from A and B
    for flags in (description.modelExchange, description.coSimulation):
        assert flags.canGetAndSetFMUstate and flags.canSerializeFMUstate and flags.providesDirectionalDerivative


@pytest.mark.parametrize("kind", KINDS)
def test_fmpy_drives_the_input_with_a_step(fmus, kind):
    step = _signal([(0.0, 0.0), (1.0, 0.0), (1.0, 2.0), (2.0, 2.0)])
    run = simulate_fmu(str(fmus["rc_input"]), fmi_type=kind, stop_time=2.0, input=step, relative_tolerance=1e-10,
                       output_interval=0.01, output=["v", "u"])
    assert run["v"][-1] == pytest.approx(2.0 * (1.0 - math.exp(-1.0)), rel=1e-7)
    assert run["u"][50] == 0.0 and run["u"][-1] == 2.0


@pytest.mark.parametrize("kind", KINDS)
def test_an_input_fmpy_does_not_set_follows_its_default(fmus, kind):
    run = simulate_fmu(str(fmus["rc_input"]), fmi_type=kind, stop_time=2.0, relative_tolerance=1e-10)
    assert run["v"][-1] == pytest.approx(1.0 - math.exp(-2.0), rel=1e-7)  # the default u = 1


def test_co_simulation_holds_a_ramp_over_each_communication_step(fmus):
    h = 0.01
    run = simulate_fmu(str(fmus["rc_input"]), fmi_type="CoSimulation", stop_time=2.0,
                       input=_signal([(0.0, 0.0), (1.0, 2.0), (2.0, 2.0)]), relative_tolerance=1e-10,
                       output_interval=h)
    v = 0.0
    for k in range(200):
        u = min(2.0 * k * h, 2.0)
        v = u + (v - u) * math.exp(-h)
    assert run["v"][-1] == pytest.approx(v, rel=1e-9)


def _callbacks(messages: list):
    """Callbacks of our own, the logger collecting (status, category) into ``messages``.

    Not FMPy's default ones: their logger is a native proxy that calls the logger last given to
    any simulate_fmu(logger=...) in the process, a Python function freed since (test_fmi logs that
    way), so an FMU that logs an error through the defaults afterwards can crash the process."""
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: messages.append(
        (status, category.decode())))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    return callbacks


def _instance(path: Path, kind: str, messages: list | None = None):
    description = fmpy.read_model_description(str(path))
    cls = fmpy.fmi2.FMU2Model if kind == "ModelExchange" else fmpy.fmi2.FMU2Slave
    interface = description.modelExchange if kind == "ModelExchange" else description.coSimulation
    fmu = cls(guid=description.guid, unzipDirectory=fmpy.extract(str(path)), instanceName="test",
              modelIdentifier=interface.modelIdentifier)
    fmu.instantiate(callbacks=_callbacks([] if messages is None else messages))
    fmu.setupExperiment(tolerance=1e-10, startTime=0.0)
    return fmu, {v.name: v.valueReference for v in description.modelVariables}


@pytest.mark.parametrize("kind", KINDS)
def test_directional_derivatives_are_the_jacobians_of_the_model(fmus, kind):
    fmu, vr = _instance(fmus["inverted_pendulum"], kind)
    try:
        fmu.setReal([vr["F"]], [1.5])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        c = load_backend(bgc.compile_model(str(ROOT / "models" / "inverted_pendulum.bg")), "c")
        p, modes = c.default_parameters(), c.initial_modes()
        x, u = c.x0(p), np.array([1.5])
        states, outputs = list(c.STATE_NAMES), list(c.OUTPUT_NAMES)
        derivatives = [vr[f"der({s})"] for s in states]
        matrices = {"A": c.jacobian(0.0, x, u, p, modes), "B": c.input_jacobian(0.0, x, u, p, modes),
                    "C": c.output_jacobian(0.0, x, u, p, modes), "D": c.output_input_jacobian(0.0, x, u, p, modes)}
        for name, unknowns, knowns in (("A", derivatives, [vr[s] for s in states]), ("B", derivatives, [vr["F"]]),
                                       ("C", [vr[o] for o in outputs], [vr[s] for s in states]),
                                       ("D", [vr[o] for o in outputs], [vr["F"]])):
            for j, known in enumerate(knowns):
                column = fmu.getDirectionalDerivative(unknowns, [known], [1.0])
                np.testing.assert_allclose(column, matrices[name][:, j], rtol=1e-12, atol=1e-12, err_msg=name)
        seed = np.array([0.3, -1.0, 2.0, 0.5])  # a combination of knowns: the product with the seeds
        combined = fmu.getDirectionalDerivative(derivatives, [vr[s] for s in states] + [vr["F"]], [*seed, 2.0])
        np.testing.assert_allclose(combined, matrices["A"] @ seed + matrices["B"][:, 0] * 2.0, rtol=1e-12, atol=1e-12)
    finally:
        fmu.terminate()
        fmu.freeInstance()


def _steps(fmu, vr, start: float, stop: float, h: float = 0.25) -> list[float]:
    values, t = [], start
    while t < stop - 1e-12:
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        t += h
        values.append(fmu.getReal([vr["omega"], vr["i_a"]]))
    return values


def test_a_co_simulation_state_set_back_repeats_the_run(fmus):
    """The shunt motor from 2 s to 3.5 s, across its load step at 2.5 s: the same numbers again."""
    fmu, vr = _instance(fmus["shunt_motor"], "CoSimulation")
    try:
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        _steps(fmu, vr, 0.0, 2.0)
        state = fmu.getFMUstate()
        first = _steps(fmu, vr, 2.0, 3.5)
        fmu.setFMUstate(state)
        assert _steps(fmu, vr, 2.0, 3.5) == first
        serialized = fmu.serializeFMUstate(state)
        fmu.freeFMUstate(state)
        _steps(fmu, vr, 3.5, 4.0)
        restored = fmu.deSerializeFMUstate(serialized)
        fmu.setFMUstate(restored)
        assert _steps(fmu, vr, 2.0, 3.5) == first
        fmu.freeFMUstate(restored)
        assert first[1][0] == pytest.approx(172.459, rel=1e-4)  # at t = 2.5 s, the load step (CASES: 172.459)
        assert 110.0 < first[-1][0] < 120.0  # 1 s after the load step, on its way down to the steady 116.6 rad/s
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_a_serialised_state_of_another_fmu_is_refused(fmus):
    messages: list = []
    fmu, _ = _instance(fmus["shunt_motor"], "CoSimulation", messages)
    other, _ = _instance(fmus["rc_input"], "CoSimulation")
    try:
        for instance in (fmu, other):
            instance.enterInitializationMode()
            instance.exitInitializationMode()
        state = other.getFMUstate()
        foreign = other.serializeFMUstate(state)
        other.freeFMUstate(state)
        with pytest.raises(fmpy.fmi1.FMICallException, match="fmi2DeSerializeFMUstate"):
            fmu.deSerializeFMUstate(foreign)
        assert messages == [(3, "logError")]  # fmi2Error, reported in the category logError
    finally:
        for instance in (fmu, other):
            instance.terminate()
            instance.freeInstance()
