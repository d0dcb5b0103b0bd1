"""End-to-end simulation of chapter models: bgc against scipy with a hand-written right-hand side.

For each model, four simulations of the same scenario with the same method (Dormand-Prince
5(4): scipy's RK45, and the embedded integrator of the C runtime and the driver) and the same rtol/atol:

- bgc native: ``bgc.simulate(..., method="native")`` on the C backend: the whole run in the C runtime
  built into the model's library, called once (the default for a C model);
- bgc C: ``bgc.simulate`` on the model's generated C, loaded through ``bgc.build.load_backend``, stepped
  by scipy's RK45 from Python (one ctypes call per right-hand side);
- bgc driver: the standalone C program ``<model>_main`` (``compile_system(..., main=True)``, built
  with ``cc -std=c99 -O2``), run as a process writing its CSV;
- scipy by hand: ``scipy.integrate.solve_ivp`` on the equations written by hand in this module,
  integrated piecewise between the known switching instants and restarted at each mode event,
  with the mode logic written by hand (the quarter vehicle's stick-slip).

All must agree (states on a grid of sampled times and the final state, and the times of
the mode changes) to ``AGREEMENT`` before any time counts; a row that does not is reported as
failed and not timed.  Times are wall-clock medians, ratios are against scipy by hand.
"""

from __future__ import annotations

import math
import statistics
import subprocess
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy
from scipy.integrate import solve_ivp

from .harness import ROOT, Config, Section, Table, fmt_ratio, fmt_time, median_time, ratio

__all__ = ["run", "CASES", "Case", "HandRun", "METHOD", "RTOL", "ATOL", "AGREEMENT", "EVENT_AGREEMENT"]

METHOD, RTOL, ATOL = "RK45", 1e-8, 1e-10  # the driver's integrator and its default tolerances
#: |a - b| <= AGREEMENT * max |state| over the run, for every state at every sampled time.
#: bgc.simulate takes the hand-written run's very steps where no state event intervenes (measured:
#: 4e-16 to 3e-10); the driver's own Dormand-Prince steps differ by its global error (up to 3e-8);
#: the quarter vehicle's stick events, located 1e-6 s apart by the two mode logics, give 5e-7.
#: A wrong equation, parameter or switching instant is off by far more than 1e-5.
AGREEMENT = 1e-5
#: s, the times of the mode changes.  Measured up to 1.2e-6 s between bgc and the hand-written run
#: on the quarter vehicle's stick events: v1 - v2 comes back to zero at a shallow slope, and a
#: root's time is off by its value's error over that slope.
EVENT_AGREEMENT = 1e-5
SAMPLES = 100  # sampled intervals of the reported grid


@dataclass(frozen=True)
class HandRun:
    """A hand-written simulation's states at the grid times, and its mode changes (time, new mode)."""

    x: numpy.ndarray  # (len(grid), n_states)
    mode_changes: list[tuple[float, float]] = field(default_factory=list)


@dataclass(frozen=True)
class Case:
    """One chapter scenario: the model, its span, parameter overrides and the hand-written run."""

    model: str
    title: str
    t_end: float
    quick_t_end: float
    parameters: tuple[tuple[str, float], ...]
    hand: Callable[[dict, float, numpy.ndarray], HandRun]  # (parameters by name, t_end, grid) -> run


def run(config: Config) -> Section:
    section = Section("simulation", "End-to-end simulation of chapter models")
    table = Table(f"bgc against scipy solve_ivp with a hand-written rhs ({METHOD}, rtol {RTOL:g}, atol {ATOL:g}; "
                  "wall time per simulation)",
                  ["model", "span", "agreement", "bgc native", "bgc C", "bgc driver", "scipy by hand",
                   "native / hand", "bgc C / hand", "driver / hand"])
    for case in CASES:
        _measure(case, config, table)
    table.notes += _notes(table)
    section.tables.append(table)
    section.headlines.update(_headlines(table))
    return section


# ---- measuring one case ------------------------------------------------------------------------


def _measure(case: Case, config: Config, table: Table) -> None:
    t_end = case.quick_t_end if config.quick else case.t_end
    grid = numpy.linspace(0.0, t_end, SAMPLES + 1)
    compiled, driver = _build(case.model, config.work)
    parameters = _parameter_values(compiled, case.parameters)
    simulations = {
        "native": lambda: _bgc(compiled, case, t_end, "native"),
        "bgc": lambda: _bgc(compiled, case, t_end),
        "driver": lambda: _driver(driver, case, t_end),
        "hand": lambda: case.hand(parameters, t_end, grid),
    }
    hand = simulations["hand"]()
    checks = {name: _agreement(_on_grid(simulations[name](), grid), hand) for name in ("native", "bgc", "driver")}
    span = f"0..{t_end:g} s"
    failed = next((name for name in ("native", "bgc") if not checks[name].passed), None)
    if failed is not None:
        label = {"native": "bgc native", "bgc": "bgc C"}[failed]
        table.add([case.title, span, f"failed: {label} {checks[failed].text}", "not timed", "not timed", "not timed",
                   "not timed", "", "", ""], model=case.model, t_end=t_end, check_passed=False,
                  checks={k: vars(v) for k, v in checks.items()})
        return
    timed = ["native", "bgc", "hand"] + (["driver"] if checks["driver"].passed else [])
    runs = [{name: median_time(simulations[name], 1) for name in timed} for _ in range(config.times())]
    seconds = {name: statistics.median(r[name] for r in runs) for name in timed}
    bgc_ratio = statistics.median(ratio(r["bgc"], r["hand"]) for r in runs)  # each run's: the same load
    native_ratio = statistics.median(ratio(r["native"], r["hand"]) for r in runs)
    driver_ratio = statistics.median(ratio(r["driver"], r["hand"]) for r in runs) if "driver" in seconds else math.nan
    agreement = "; ".join(f"{label} {checks[k].text}"
                          for k, label in (("native", "native"), ("bgc", "C"), ("driver", "driver")))
    table.add([case.title, span, agreement, fmt_time(seconds["native"]), fmt_time(seconds["bgc"]),
               fmt_time(seconds["driver"]) if "driver" in seconds else "failed, not timed", fmt_time(seconds["hand"]),
               fmt_ratio(native_ratio), fmt_ratio(bgc_ratio), fmt_ratio(driver_ratio) if "driver" in seconds else ""],
              model=case.model, t_end=t_end, check_passed=True, checks={k: vars(v) for k, v in checks.items()},
              **{f"{k}_seconds": v for k, v in seconds.items()}, bgc_over_hand=bgc_ratio,
              native_over_hand=native_ratio, driver_over_hand=driver_ratio)


@dataclass
class _Check:
    passed: bool
    state_difference: float  # max over states and times of |a - b| / max |b|
    event_difference: float  # max |t_a - t_b| over the mode changes, s
    text: str


@dataclass(frozen=True)
class _Sampled:
    x: numpy.ndarray
    mode_changes: list[tuple[float, float]]


def _agreement(run: _Sampled, hand: HandRun) -> _Check:
    scale = numpy.maximum(numpy.max(numpy.abs(hand.x), axis=0), numpy.finfo(float).tiny)
    state = float(numpy.max(numpy.abs(run.x - hand.x) / scale))
    if len(run.mode_changes) != len(hand.mode_changes) or any(
            a[1] != b[1] for a, b in zip(run.mode_changes, hand.mode_changes, strict=True)):
        return _Check(False, state, math.inf, f"modes differ: {run.mode_changes} vs {hand.mode_changes}")
    event = float(max((abs(a[0] - b[0]) for a, b in zip(run.mode_changes, hand.mode_changes, strict=True)),
                      default=0.0))
    passed = bool(state <= AGREEMENT and event <= EVENT_AGREEMENT)
    text = f"{state:.1e}" + (f", events {event:.1e} s" if hand.mode_changes else "")
    return _Check(passed, state, event, text if passed else f"{text} (over the tolerance)")


def _on_grid(result, grid: numpy.ndarray) -> _Sampled:
    """(t, x, mode changes) -> the states at the rows nearest the grid times (the later of a tie)."""
    t, x, changes = result
    rows = [int(len(t) - 1 - numpy.argmin(numpy.abs(t[::-1] - tg))) for tg in grid]
    return _Sampled(numpy.asarray(x)[rows], changes)


# ---- the three simulations -----------------------------------------------------------------------


def _build(model: str, work: Path):
    """The model's generated C loaded through ctypes, and its standalone driver program."""
    from bgc.build import find_compiler, load_backend
    from bgc.codegen import compile_system, write_files
    from bgc.pipeline import compile_file

    files = compile_system(compile_file(str(ROOT / "models" / f"{model}.bg")), "all", main=True)
    base = Path(work) / "simulation" / model
    model_files = {n: t for n, t in files.items() if not n.endswith("_main.c")}
    write_files(base / "model", model_files, remove_stale=True)
    compiled = load_backend(base / "model", "c", cache_dir=Path(work) / "bgc-cache")
    driver_dir = base / "driver"
    changed = write_files(driver_dir, {n: t for n, t in files.items() if n.endswith((".c", ".h"))})
    binary = driver_dir / f"{model}_main"
    if changed or not binary.is_file():
        command = [*find_compiler(), "-std=c99", "-O2", "-o", str(binary), str(driver_dir / f"{model}.c"),
                   str(driver_dir / f"{model}_main.c"), "-lm"]
        result = subprocess.run(command, capture_output=True, text=True)
        if result.returncode != 0:
            raise RuntimeError(f"building the {model} driver failed:\n{result.stderr}")
    return compiled, binary


def _parameter_values(compiled, overrides) -> dict[str, float]:
    values = dict(zip(compiled.PARAMETER_NAMES, compiled.default_parameters(), strict=True))
    return {name: float(v) for name, v in {**values, **dict(overrides)}.items()}


def _bgc(compiled, case: Case, t_end: float, method: str = METHOD):
    import bgc

    result = bgc.simulate(compiled, t_end, parameters=dict(case.parameters), method=method,
                          rtol=RTOL, atol=ATOL, points=SAMPLES + 1)
    changes = [(float(e.t), float(e.modes[0])) for e in result.events if e.fired]
    return result.t, result.x, changes


def _driver(binary: Path, case: Case, t_end: float):
    command = [str(binary), "--t-end", repr(t_end), "--dt", repr(t_end / SAMPLES), "--rtol", repr(RTOL),
               "--atol", repr(ATOL)]
    if case.parameters:
        command += ["--set", *(f"{name}={value!r}" for name, value in case.parameters)]
    out = subprocess.run(command, capture_output=True, text=True, timeout=300)
    if out.returncode != 0:
        raise RuntimeError(f"{binary.name} failed ({out.returncode}): {out.stderr}")
    lines = out.stdout.splitlines()
    data = numpy.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    n_states, n_modes = _count(binary, "N_STATES"), _count(binary, "N_MODES")
    t, x = data[:, 0], data[:, 1:1 + n_states]
    mode = data.shape[1] - n_modes  # columns: t, states, outputs, modes; an event instant is a pair of rows
    changes = [(float(data[i, 0]), float(data[i + 1, mode])) for i in range(len(data) - 1)
               if n_modes and data[i, 0] == data[i + 1, 0] and data[i, mode] != data[i + 1, mode]]
    return t, x, changes


def _count(binary: Path, what: str) -> int:
    """A count (N_STATES, N_MODES) from the generated header next to the driver."""
    model = binary.name.removesuffix("_main")
    header = (binary.parent / f"{model}.h").read_text(encoding="utf-8")
    line = next(line for line in header.splitlines() if line.startswith(f"#define {model.upper()}_{what} "))
    return int(line.split()[2])


# ---- the hand-written models -------------------------------------------------------------------


def _segments(rhs_on: Callable, breaks: list[float], x0, grid: numpy.ndarray) -> HandRun:
    """solve_ivp from break to break, the rhs of each segment built by ``rhs_on(t_start, t_stop)``."""
    x, start, rows = numpy.asarray(x0, dtype=float), 0.0, {}
    for stop in breaks:
        inside = numpy.nonzero((grid >= start) & (grid < stop))[0]
        solution = solve_ivp(rhs_on(start, stop), (start, stop), x, method=METHOD, rtol=RTOL, atol=ATOL,
                             t_eval=numpy.append(grid[inside], stop))
        if not solution.success:
            raise RuntimeError(f"solve_ivp failed at t = {solution.t[-1]}: {solution.message}")
        rows.update(zip(inside.tolist(), solution.y.T, strict=False))
        x, start = solution.y[:, -1], stop
    rows[len(grid) - 1] = x
    return HandRun(numpy.array([rows[i] for i in range(len(grid))]))


def shunt_motor(par: dict, t_end: float, grid: numpy.ndarray) -> HandRun:
    """Borutzky 12.2, eqs 12.14: states the armature flux L_a i_a and the momentum J_m omega."""
    E, R_f, R_a, R_m, K = par["E"], par["R_f"], par["R_a"], par["R_m"], par["K"]
    L_a, J_m, M_load, t_step = par["L_a"], par["J_m"], par["M_load"], par["t_step"]
    psi = K * E / R_f  # flux of the field current i_f = E / R_f

    def rhs_on(start, stop):
        load = M_load if start >= t_step else 0.0

        def rhs(t, x):
            i_a, omega = x[0] / L_a, x[1] / J_m
            return [E - R_a * i_a - psi * omega, psi * i_a - R_m * omega + load]
        return rhs

    breaks = [t for t in (t_step,) if 0.0 < t < t_end] + [t_end]
    return _segments(rhs_on, breaks, [0.0, 0.0], grid)


def three_tank(par: dict, t_end: float, grid: numpy.ndarray) -> HandRun:
    """Borutzky 12.10, eqs 12.72 and the PID of 12.76 -> saturation -> first-order lag (scenario 1).

    States: the three tank volumes, the PID's integral xi and derivative filter z, the lag output."""
    g, A_T, A_V, rho = par["g"], par["A_T"], par["A_V"], par["rho"]
    K, T_i, T_d, N = par["K_c"], par["T_i"], par["T_d"], par["N_d"]
    k_p, tau, Q_min, Q_max, h_set = par["k_p"], par["tau_p"], par["Q_min"], par["Q_max"], par["h_set"]
    assert par["scenario"] == 1 and par["p0"] == 0.0

    def orifice(dp):
        return A_V * math.copysign(math.sqrt(2.0 * abs(dp) / rho), dp) if dp else 0.0

    def rhs(t, x):
        p1, p2, p3 = (rho * g * v / A_T for v in x[:3])
        q12, q23, q30 = orifice(p1 - p2), orifice(p2 - p3), orifice(p3)
        error = h_set - p3 / (rho * g)
        y = K * (error + x[3] + N * (error - x[4]))
        pump = min(max(y, Q_min), Q_max)
        return [x[5] - q12, q12 - q23, q23 - q30, error / T_i, N * (error - x[4]) / T_d, (k_p * pump - x[5]) / tau]

    return _segments(lambda start, stop: rhs, [t_end], numpy.zeros(6), grid)


def buck_converter(par: dict, t_end: float, grid: numpy.ndarray) -> HandRun:
    """Borutzky 12.8, eqs 12.47: L di/dt = m E - R_on i - u, C du/dt = i - u/R, m the PWM signal.

    States: the inductor flux L i and the capacitor charge C u; integrated from edge to edge."""
    E, R_on, L, C, R, T, alpha = (par[k] for k in ("E", "R_on", "L", "C", "R", "T", "alpha"))
    edges = sorted({k * T + offset for k in range(int(t_end / T) + 1) for offset in (0.0, alpha * T)})

    def rhs_on(start, stop):
        phase = start - T * math.floor(start / T + 1e-9)  # the segment starts at an edge: k T or k T + alpha T
        on = phase < alpha * T * (1 - 1e-9)  # m = 1 on the segment

        def rhs(t, x):
            i, u = x[0] / L, x[1] / C
            return [(E if on else 0.0) - R_on * i - u, i - u / R]
        return rhs

    breaks = [t for t in edges if 0.0 < t < t_end] + [t_end]
    return _segments(rhs_on, breaks, [0.0, 0.0], grid)


def quarter_vehicle(par: dict, t_end: float, grid: numpy.ndarray) -> HandRun:
    """Borutzky 12.7, eqs 12.42-12.44 with the mode logic of Figs. 12.37/12.38, by hand.

    States in bgc's order: tyre_k.q (the tyre deflection u - x1), wheel.p, strut_k.q (x1 - x2),
    chassis.p, x1, x2.  Stick (b = 1): the strut force carries the constraint force lambda of eq. 12.43
    (corrected), and the strut breaks loose when |lambda| rises to F_H.  Slip (b = 0): the friction
    F_s s with s the sign of v1 - v2 on the segment (sign(lambda) when slipping starts); when
    v1 - v2 comes back to zero the strut sticks if |lambda| <= F_s (momenta set to the common
    velocity), else it slips on the other way.  Every mode event restarts solve_ivp."""
    m_w, r_w, k_w, r_c, k_c = par["m_w"], par["r_w"], par["k_w"], par["r_c"], par["k_c"]
    F_H, F_s, m_c, t0, t1, u1 = par["F_H"], par["F_s"], par["m_c"], par["t0"], par["t1"], par["u1"]
    mu = m_c / (m_w + m_c)

    def lam(x, road):
        v1, v2 = x[1] / m_w, x[3] / m_c
        return -k_c * x[2] + r_c * (v2 - v1) + k_w * mu * x[0] - r_w * mu * (v1 - road)

    def rhs_for(b, s, road):
        def rhs(t, x):
            v1, v2 = x[1] / m_w, x[3] / m_c
            strut = k_c * x[2] + r_c * (v1 - v2) + (lam(x, road) if b else F_s * s)
            return [road - v1, k_w * x[0] + r_w * (road - v1) - strut, v1 - v2, strut, v1, v2]
        return rhs

    def event_for(b, s, road):
        if b:
            def breakaway(t, x):
                return abs(lam(x, road)) - F_H
            breakaway.terminal, breakaway.direction = True, 1
            return breakaway

        def back_to_zero(t, x):
            return x[1] / m_w - x[3] / m_c
        back_to_zero.terminal, back_to_zero.direction = True, -s
        return back_to_zero

    x, t, b, s, rows, changes = numpy.zeros(6), 0.0, 1, 0.0, {}, []
    breaks = [v for v in (t0, t1) if 0.0 < v < t_end] + [t_end]
    while t < t_end:
        stop = next(v for v in breaks if v > t)
        road = u1 / (t1 - t0) if t0 <= t < t1 else 0.0
        inside = numpy.nonzero((grid >= t) & (grid < stop))[0]
        solution = solve_ivp(rhs_for(b, s, road), (t, stop), x, method=METHOD, rtol=RTOL, atol=ATOL,
                             t_eval=numpy.append(grid[inside], stop), events=event_for(b, s, road))
        if not solution.success:
            raise RuntimeError(f"solve_ivp failed at t = {solution.t[-1]}: {solution.message}")
        rows.update(zip(inside.tolist(), solution.y.T, strict=False))  # up to the event, if one stopped it
        if solution.status != 1:  # reached the break
            x, t = solution.y[:, -1], stop
            continue
        t, x = float(solution.t_events[0][0]), numpy.array(solution.y_events[0][0])
        if b:
            b, s = 0, math.copysign(1.0, lam(x, road))
        elif abs(lam(x, road)) <= F_s:
            b, common = 1, (x[1] + x[3]) / (m_w + m_c)
            x[1], x[3] = m_w * common, m_c * common
        else:
            s = math.copysign(1.0, lam(x, road))
            continue  # slips on the other way: no mode change
        changes.append((t, float(b)))
    rows[len(grid) - 1] = x
    return HandRun(numpy.array([rows[i] for i in range(len(grid))]), changes)


def heat_exchanger(par: dict, t_end: float, grid: numpy.ndarray) -> HandRun:
    """Borutzky 12.13, eqs 12.90-12.91 with the PID of Fig. 12.81 (scenario 1, controlled).

    States in bgc's order: the water's and the oil's enthalpy (c m T), the PID's integral xi and
    derivative filter z, the valve lag's output (the water mass flow).  Integrated from step to
    step of the set point, the oil mass flow and the oil inlet temperature."""
    c_w, m_w, c_oil, m_oil, k, A = (par[n] for n in ("c_w", "m_w", "c_oil", "m_oil", "k", "A"))
    K, T_i, T_d, N = par["K_c"], par["T_i"], par["T_d"], par["N_d"]
    T_i_w, u_min, u_max, k_valve, tau = (par[n] for n in ("T_i_w", "u_min", "u_max", "k_valve", "tau_valve"))
    assert par["controlled"] == 1  # so T_oil0 (a constant of the scenario) is 33.6 C

    def rhs_on(start, stop):
        t_set, t_flow, t_inlet = par["t_set"], 4000.0, 8000.0  # t_flow, t_inlet: constants of scenario 1
        T_set = par["T_set1"] if start >= t_set else par["T_set0"]
        mdot_oil = par["mdot_oil0"] * (1.1 if start >= t_flow else 1.0)
        T_in_oil = par["T_i_oil0"] + (5.0 if start >= t_inlet else 0.0)

        def rhs(t, x):
            T_w, T_o, mdot_w = x[0] / (c_w * m_w), x[1] / (c_oil * m_oil), x[4]
            hot, cold = T_in_oil - T_w, T_o - T_i_w
            lmtd = (hot + cold) / 2 if abs(hot - cold) < 1e-9 else (hot - cold) / (math.log(hot) - math.log(cold))
            Q = k * A * lmtd
            error = T_set - T_o
            command = min(max(K * (error + x[2] + N * (error - x[3])), u_min), u_max)
            return [c_w * mdot_w * (T_i_w - T_w) + Q, c_oil * mdot_oil * (T_in_oil - T_o) - Q, error / T_i,
                    (error - x[3]) * N / T_d, (k_valve * command - x[4]) / tau]
        return rhs

    x0 = [c_w * m_w * par["T_w0"], c_oil * m_oil * 33.6, par["u_I0"] / K, 0.0, k_valve * par["u_I0"]]
    breaks = [t for t in (par["t_set"], 4000.0, 8000.0) if 0.0 < t < t_end] + [t_end]
    return _segments(rhs_on, breaks, x0, grid)


CASES = (
    Case("shunt_motor", "shunt motor 12.2 (run-up, load step at 2.5 s)", 10.0, 3.0, (), shunt_motor),
    Case("three_tank", "three tank 12.10 (PID level control, set point step)", 1000.0, 50.0, (("scenario", 1.0),),
         three_tank),
    Case("buck_converter", "buck converter 12.8 (20 switching periods)", 0.02, 0.002, (), buck_converter),
    Case("quarter_vehicle", "quarter vehicle 12.7 (stick-slip)", 2.0, 0.2, (), quarter_vehicle),
    Case("heat_exchanger", "heat exchanger 12.13 (PID control of the oil outlet temperature)", 10000.0, 2000.0,
         (("controlled", 1.0),), heat_exchanger),
)


# ---- reporting ---------------------------------------------------------------------------------


def _headlines(table: Table) -> dict[str, str]:
    timed = [d for d in table.data if d.get("check_passed")]
    out = {}
    if timed:
        native = [d["native_over_hand"] for d in timed]
        out["simulation bgc native / scipy hand (median over models)"] = (
            f"{fmt_ratio(statistics.median(native))} (target <= 0.05, 20x faster: "
            f"{'met' if statistics.median(native) <= 0.05 else 'missed'})")
        out["simulation bgc C / scipy hand (median over models)"] = (
            f"{fmt_ratio(statistics.median(d['bgc_over_hand'] for d in timed))} "
            f"({len(timed)} of {len(table.data)} models agree)")
        drivers = [d["driver_over_hand"] for d in timed if not math.isnan(d["driver_over_hand"])]
        if drivers:
            out["simulation C driver / scipy hand (median over models)"] = fmt_ratio(statistics.median(drivers))
    return out


def _notes(table: Table) -> list[str]:
    notes = [
        f"agreement: max over states and sampled times ({SAMPLES + 1} instants and the end) of |bgc - hand| / "
        f"max |hand| (each state over the run) against the hand-written run, tolerance {AGREEMENT:g}; mode changes to "
        f"{EVENT_AGREEMENT:g} s. A model that does not agree is not timed.",
        "Times are medians of the runs, the three simulations taking turns; ratios are medians of each run's. "
        "bgc native and bgc C include bgc.simulate's event handling and its outputs at the reported instants "
        "(native: the rows come back by a ctypes callback each); the driver "
        "time includes starting the process and writing its CSV; scipy by hand is solve_ivp alone.",
    ]
    slower = [d for d in table.data if d.get("check_passed") and d["bgc_over_hand"] > 1]
    if slower:
        notes.append("bgc C is slower than scipy by hand for " + ", ".join(
            f"{d['model']} ({fmt_ratio(d['bgc_over_hand'])})" for d in slower) + ". " + SIMULATE_PROFILE)
    return notes


#: What the profile of bgc.simulate on the C backend shows, and what would close the gap.
SIMULATE_PROFILE = (
    "Profile (cProfile, three tank): the solver takes the same steps as the hand-written run (the results agree "
    "to 1e-10), but about 70% of the time is the ctypes call of each rhs: CModel._call checks and converts its "
    "four arrays (numpy.ctypeslib.ndpointer.from_param, ctypes.cast, ascontiguousarray) and looks the function up "
    "by name on every call, about 11 us against 4.6 us for the generated Python rhs and well under 1 us in C. "
    "Passing the arrays as c_void_p addresses, with the function looked up once and the addresses of p and modes "
    "taken once per segment, measured 2.7 us. The quarter vehicle's friction sign(v1 - v2) is held on its branch "
    "within a step, its zero crossing ending the step (bgc.equations.branches), as the hand-written run holds the "
    "friction direction between events: before that, stages past the zero saw the friction reversed (889 rejected "
    "steps of 1394).")
