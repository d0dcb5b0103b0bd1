"""The analysis commands of ``bgc``: steady, linearize, bode, spectrum (argparse wiring + printing)."""

from __future__ import annotations

import argparse

__all__ = ["add_analysis_commands", "ANALYSIS_HANDLERS"]


def add_analysis_commands(commands, model_arguments, simulation_arguments, input_arguments) -> None:
    steady = commands.add_parser(
        "steady", help="steady state (or, for switched models, cycle means and ripple)",
        description="Simulate for --t-end seconds, then find the steady state by root finding on the "
                    "right-hand side, seeded by the simulated end state. For periodically switched models "
                    "(PWM) print the mean and the peak-to-peak ripple of every state and output over the "
                    "last period instead.")
    model_arguments(steady)
    simulation_arguments(steady, default_t_end=100.0)
    input_arguments(steady)
    linear = commands.add_parser(
        "linearize", help="A, B, C, D, transfer function, poles and zeros",
        description="Linearise the model about an operating point (symbolically, from the equations) and "
                    "print A, B, C, D, the transfer function from --input to --output, its poles and zeros, "
                    "and pole-zero cancellations.")
    model_arguments(linear)
    _io_arguments(linear)
    linear.add_argument("--at", choices=("x0", "steady"), default="x0",
                        help="operating point: the initial state, or the steady state (default x0)")
    simulation_arguments(linear, default_t_end=100.0)
    bode = commands.add_parser("bode", help="magnitude and phase of a transfer function",
                               description="Frequency response of the linearised model from --input to --output.")
    model_arguments(bode)
    _io_arguments(bode)
    bode.add_argument("--from", dest="w_from", type=float, default=1e-3, help="lowest omega in rad/s")
    bode.add_argument("--to", dest="w_to", type=float, default=1e3, help="highest omega in rad/s")
    bode.add_argument("--count", type=int, default=31, help="number of frequencies (log-spaced)")
    bode.add_argument("--at", choices=("x0", "steady"), default="x0", help="operating point")
    simulation_arguments(bode, default_t_end=100.0)
    spectrum = commands.add_parser("spectrum", help="power spectral density of a simulated variable",
                                   description="Simulate, then print the strongest peaks of the power spectral "
                                               "density of --var over [--from, t-end].")
    model_arguments(spectrum)
    input_arguments(spectrum)
    spectrum.add_argument("--var", required=True, help="the variable to analyse")
    spectrum.add_argument("--from", dest="t_from", type=float, default=0.0, help="start of the window in s")
    spectrum.add_argument("--peaks", type=int, default=5, help="how many peaks to print")
    simulation_arguments(spectrum, default_t_end=100.0)


def _io_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--input", required=True, help="name of a model input")
    parser.add_argument("--output", required=True, help="name of a model output")
    parser.add_argument("--u0", action="append", default=[], metavar="NAME=VALUE",
                        help="the operating value of an input (repeatable; default: its declared default at "
                             "t = 0), also while the steady state is simulated")


def _compiled(args):
    """The model compiled (derived parameters named by --set made tunable) and its parameter vector,
    every --set name checked."""
    from .api import compile_overridable, load_compiled
    from .simulate import parameter_vector

    system = compile_overridable(args.model, args.model_name, _named(args))
    compiled = load_compiled(system, args.backend)
    return system, compiled, parameter_vector(compiled, _named(args))


def _run(args, variables=()):
    from .cli import check_variables
    from .simulate import simulate

    system, compiled, parameters = _compiled(args)
    check_variables(compiled, variables, "--var")
    result = simulate(compiled, args.t_end, parameters=_named(args), inputs=_inputs(args), method=args.method,
                      rtol=args.rtol, atol=args.atol, points=args.points)
    return system, compiled, parameters, result


def _inputs(args) -> dict:
    """The inputs of a run: --input sources (simulate, steady, spectrum) or --u0 values (linearize, bode)."""
    from .cli import _assignments, _input_sources

    if hasattr(args, "u0"):
        return _assignments(args.u0, "--u0")
    return _input_sources(args.input)


def _named(args) -> dict[str, float]:
    from .cli import _assignments

    return _assignments(args.set)


def _steady(args) -> int:
    import numpy as np  # here, not at the top: `bgc --help` should not load numpy

    from .analysis import cycle_summary, steady_state

    system, compiled, p, result = _run(args)
    periods = compiled.periodic_events(p)
    if len(periods):
        period = float(np.asarray(periods).reshape(-1, 2)[0, 0])
        print(f"periodically switched (period {period:g} s): last period before t = {result.t[-1]:g} s")
        print(f"  {'variable':<20} {'mean':>14} {'ripple (p-p)':>14}")
        for name in result.state_names + result.output_names:
            summary = cycle_summary(result, name, period)
            print(f"  {name:<20} {summary.mean:>14.8g} {summary.ripple:>14.6g}")
        return 0
    state = steady_state(compiled, p, compiled.initial_modes(), result.x[-1], t=float(result.t[-1]), u=result.u[-1])
    print(f"steady state (max |dx/dt| = {state.residual:.3g}):")
    for name, value in {**state.states, **state.outputs}.items():
        print(f"  {name:<20} {value: .10g}")
    return 0


def _linear(args):
    from .analysis import linearize, steady_state

    if args.at == "steady":
        system, compiled, p, result = _run(args)
        point = steady_state(compiled, p, compiled.initial_modes(), result.x[-1], u=result.u[-1]).states
    else:
        system, compiled, p = _compiled(args)
        point = dict(zip(compiled.STATE_NAMES, compiled.x0(p), strict=True))
    return linearize(compiled, [args.input], [args.output], at=point, parameters=_named(args), u0=_inputs(args))


def _linearize(args) -> int:
    import numpy as np

    from .analysis import transfer_function

    lin = _linear(args)
    np.set_printoptions(precision=6, suppress=True, linewidth=120)
    print(f"states: {', '.join(lin.states)}")
    for label, matrix in (("A", lin.A), ("B", lin.B), ("C", lin.C), ("D", lin.D)):
        print(f"{label} =\n{matrix}")
    tf = transfer_function(lin, args.input, args.output)
    print(f"G(s) = {args.output}/{args.input} = {tf.as_sympy()}")
    print(f"poles: {_roots(tf.poles)}")
    print(f"zeros: {_roots(tf.zeros)}")
    if len(tf.cancelled):
        print(f"cancelled pole-zero pairs: {_roots(tf.cancelled)}")
    print(f"eigenvalues of A: {_roots(lin.eigenvalues)}")
    return 0


def _roots(values) -> str:
    return ", ".join(f"{v.real:.6g}" + (f"{v.imag:+.6g}j" if abs(v.imag) > 1e-12 else "") for v in values) or "none"


def _bode(args) -> int:
    import numpy as np

    from .analysis import frequency_response

    lin = _linear(args)
    omega = np.logspace(np.log10(args.w_from), np.log10(args.w_to), args.count)
    magnitude, phase = frequency_response(lin, args.input, args.output, omega)
    print(f"  {'omega [rad/s]':>14} {'|G| [dB]':>12} {'phase [deg]':>12}")
    for w, m, ph in zip(omega, magnitude, phase, strict=True):
        print(f"  {w:>14.6g} {m:>12.4f} {ph:>12.3f}")
    return 0


def _spectrum(args) -> int:
    from .analysis import power_spectrum

    _, _, _, result = _run(args, [args.var])
    omega, density = power_spectrum(result.t, result[args.var], args.t_from)
    peaks = [k for k in range(1, len(density) - 1) if density[k] >= density[k - 1] and density[k] > density[k + 1]]
    peaks = sorted(peaks, key=lambda k: -density[k])[: args.peaks]
    top = density[peaks[0]] if peaks else 1.0
    print(f"strongest peaks of the power spectral density of {args.var}:")
    for k in sorted(peaks):
        print(f"  omega = {omega[k]:.6g} rad/s   relative power {density[k] / top:.4g}")
    return 0


ANALYSIS_HANDLERS = {"steady": _steady, "linearize": _linearize, "bode": _bode, "spectrum": _spectrum}
