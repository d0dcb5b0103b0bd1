"""The ``bgc`` command line: a thin layer over the API; user errors print and exit 2."""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence

from . import __version__, contract
from .diagnostics import BgcError, render_all

EXIT_USER_ERROR = 2


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bgc", description="bgc, a bond-graph compiler: .bg models to simulation code.",
        epilog="Run 'bgc COMMAND --help' for the options of a command.")
    parser.add_argument("--version", action="version", version=f"bgc {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    check = commands.add_parser(
        "check", help="parse and validate a model, check its units, assign causality, print a summary",
        description="Parse and validate a .bg model, infer and check its units (a mismatch is an error, a unit "
                    "the model leaves open is not), assign causality (SCAP, so that a causal conflict is an "
                    "error here), and print a summary: elements by kind, bonds, parameters, signals, declared "
                    "states, modes, events, outputs and the causality of the storage elements. The equations are "
                    "not derived: algebraic loops and singular constraints are found by 'bgc equations' and "
                    "'bgc compile'. Errors are printed as file:line:col: error: ... and the exit code is 2.")
    _model_arguments(check)
    check.add_argument("--units", action="store_true",
                       help="also list every bond's effort and flow units and domain, and the inferred units")
    check.add_argument("--strict-units", action="store_true",
                       help="warn about every quantity and bond whose unit the model leaves open")
    causality = commands.add_parser(
        "causality", help="print the causal stroke of every bond and the causality of storage elements",
        description="Assign causality (SCAP) and print every bond with the end that carries its causal "
                    "stroke, the causality (integral or derivative) of every storage element, and the "
                    "decisions taken, to compare with a hand-drawn causal bond graph.")
    _model_arguments(causality)
    equations = commands.add_parser(
        "equations", help="print the sorted equations of a model",
        description="Derive the equation system and print it in evaluation order: states, derived "
                    "constants, sorted bond-variable assignments, derivatives, outputs and decisions.")
    _model_arguments(equations)
    compile_ = commands.add_parser(
        "compile", help="generate standalone Python and C code for a model",
        description="Compile a .bg model to a standalone Python module (standard library and numpy "
                    "only) and C99 source and header (only <math.h>), written into generated/<model>/ "
                    "unless -o is given; or, with --target fmu, to an FMI 2.0 FMU (model exchange and "
                    "co-simulation). Files are rewritten only when their content changes.")
    _model_arguments(compile_)
    compile_.add_argument("-o", "--output", metavar="DIR", help="output directory (default: generated/<model>)")
    compile_.add_argument("--target", choices=("python", "c", "all", "fmu"), default="all",
                          help="which code to generate (default: all); fmu: an FMI 2.0 FMU, <model>.fmu, written "
                               "into the current directory unless -o is given (needs the 'fmi' extra: "
                               "pip install 'bgc[fmi]')")
    compile_.add_argument("--fmi-type", choices=("me", "cs", "both"), default=None,
                          help="with --target fmu: model exchange, co-simulation or both (default: both)")
    compile_.add_argument("--method", choices=tuple(m.name for m in contract.NATIVE_METHODS), default=None,
                          help="with --target fmu: the co-simulation's integrator (default: "
                               f"{contract.NATIVE_METHODS[0].name}; rodas4 for a stiff model)")
    compile_.add_argument("--main", action="store_true",
                          help="also write <model>_main.c, a standalone C simulation driver (adaptive "
                               "Dormand-Prince 5(4) with events, CSV output; build: cc <model>.c "
                               "<model>_main.c -lm); needs --target c or all")
    _simulate_arguments(commands)
    _draw_arguments(commands)
    from .cli_analysis import add_analysis_commands

    add_analysis_commands(commands, _model_arguments, _run_arguments, _input_arguments)
    from .cli_sweep import add_sweep_command

    add_sweep_command(commands, _model_arguments, _run_arguments, _input_arguments)
    return parser


def _run_arguments(parser: argparse.ArgumentParser, default_t_end: float | None = None) -> None:
    """Options shared by every command that simulates."""
    if default_t_end is None:
        parser.add_argument("--t-end", type=float, required=True, metavar="T", help="end time in seconds")
    else:
        parser.add_argument("--t-end", type=float, default=default_t_end, metavar="T",
                            help=f"simulated time in seconds (default {default_t_end:g})")
    parser.add_argument("--backend", choices=("python", "c"), default="python",
                        help="generated Python module or compiled C (default: python)")
    native = tuple(m.name for m in contract.NATIVE_METHODS)
    parser.add_argument("--method", default=None,
                        choices=(contract.NATIVE_ALIAS, *native, "LSODA", "BDF", "Radau", "RK45", "DOP853"),
                        help=f"{', '.join(native)}: the whole run in C, with the driver's and the FMU's "
                             f"integrators (dopri5: Dormand-Prince 5(4), explicit; rodas4: Rosenbrock, L-stable, "
                             f"for stiff models; {contract.NATIVE_ALIAS}: {native[0]}; --backend c); or a scipy "
                             f"integrator stepped from Python (default: {contract.NATIVE_ALIAS} with --backend c, "
                             "else LSODA)")
    parser.add_argument("--rtol", type=float, default=1e-8, help="relative tolerance (default 1e-8)")
    parser.add_argument("--atol", type=float, default=1e-10, help="absolute tolerance (default 1e-10)")
    parser.add_argument("--points", type=int, default=1001, help="reported instants (default 1001)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="override a parameter, also a derived one (repeatable)")


def _input_arguments(parser: argparse.ArgumentParser) -> None:
    """``--input NAME=VALUE|FILE.csv``: drive an input of the model while it is simulated."""
    parser.add_argument("--input", action="append", default=[], metavar="NAME=VALUE|NAME=FILE.csv",
                        help="hold an input at VALUE, or drive it by a CSV table of rows time,value (linear "
                             "interpolation, the ends held); repeatable; other inputs follow their defaults")


def _simulate_arguments(commands) -> None:
    simulate = commands.add_parser(
        "simulate", help="compile and simulate a model, print final values and events",
        description="Compile a model (into the cache), simulate it with its events and time events, "
                    "and print the final value of every state and output and the event log. --out writes "
                    "every reported instant as CSV; --plot draws the chosen variables (needs the 'plot' "
                    "extra: pip install 'bgc[plot]').")
    _model_arguments(simulate)
    _run_arguments(simulate)
    _input_arguments(simulate)
    simulate.add_argument("--t-start", type=float, default=0.0, metavar="T", help="start time (default 0)")
    simulate.add_argument("--init", action="append", default=[], metavar="NAME=VALUE",
                          help="override the initial value of a state (the name an 'init' line sets); repeatable")
    simulate.add_argument("--vars", nargs="+", metavar="NAME", help="variables to print, write and plot")
    simulate.add_argument("--out", metavar="FILE.csv", help="write the run as CSV")
    simulate.add_argument("--max-steps", type=int, default=None, metavar="N",
                          help="the native methods' step budget, accepted and rejected steps (default 1000000; "
                               "0: none)")
    simulate.add_argument("--plot", metavar="FILE.png", help="plot the chosen variables against time")


# ---- bgc draw --------------------------------------------------------------------------------


def _draw_arguments(commands) -> None:
    draw = commands.add_parser(
        "draw", help="draw the (causal) bond graph as SVG, PNG, PDF or Graphviz DOT",
        description="Draw the bond graph left to right: element symbols, half arrows in the power direction, "
                    "bond numbers, causal strokes at the end that receives the effort, multibonds as double "
                    "lines, submodels as labelled clusters, signal connections dashed; in colour, with a legend, "
                    "storage elements in derivative causality, the bonds of algebraic loops and, if causality "
                    "assignment fails, the elements and bonds of the causal conflict (the graph is still drawn, "
                    "and the errors are printed). The format follows the suffix of -o; without -o the DOT text "
                    "is printed. SVG, PNG and PDF need Graphviz (pip install 'bgc[draw]' and the dot program); "
                    "DOT needs neither.")
    _model_arguments(draw)
    draw.add_argument("-o", "--output", metavar="FILE", help="FILE.svg, FILE.png, FILE.pdf or FILE.dot "
                                                             "(default: DOT on standard output)")
    draw.add_argument("--acausal", action="store_true", help="draw without assigning causality (no strokes)")
    draw.add_argument("--flat", action="store_true", help="expand submodels instead of framing them as clusters")


def _draw(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .diagnostics import Diagnostic
    from .draw import FORMATS, draw, render
    from .elaborate import load

    suffix = Path(args.output).suffix.lstrip(".").lower() if args.output else "dot"
    if suffix not in FORMATS:
        raise BgcError([Diagnostic(f"cannot draw to '{args.output}': the file name must end in "
                                   + ", ".join(f".{f}" for f in FORMATS), None)])
    if args.output:
        check_writable(args.output, "-o")
    model = load(args.model, args.model_name)
    drawing = draw(model, causal=not args.acausal, flat=args.flat)
    data = render(drawing, suffix)
    if args.output:
        Path(args.output).write_bytes(data)
        print(f"wrote {args.output}" + (" (the causal conflict marked)" if drawing.conflict else ""))
    else:
        sys.stdout.write(data.decode("utf-8"))
    if drawing.conflict is not None:
        sys.stderr.write(render_all(drawing.conflict, dict(model.sources)))
        return EXIT_USER_ERROR
    return 0


def _model_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", metavar="MODEL.bg", help="the bond-graph file")
    parser.add_argument("--model", dest="model_name", metavar="NAME",
                        help="which model of the file (default: the last one defined)")


def _check(args: argparse.Namespace) -> int:
    from .diagnostics import render
    from .dimensions import format_units
    from .pipeline import assign, checked_model
    from .summary import summarise

    flat, units = checked_model(args.model, args.model_name, strict_units=args.strict_units)
    if units.warnings:
        sources = dict(flat.sources)
        count = len(units.warnings)
        sys.stderr.write("".join(render(w, sources) + "\n" for w in units.warnings)
                         + f"{count} warning{'s' if count != 1 else ''} generated.\n")
    causal = assign(flat)
    print(summarise(causal.model, causal))
    if args.units:
        print(format_units(units))
    return 0


def _causality(args: argparse.Namespace) -> int:
    from .causality import format_causality
    from .pipeline import causal_model

    print(format_causality(causal_model(args.model, args.model_name)))
    return 0


def _equations(args: argparse.Namespace) -> int:
    from .equations import format_equations
    from .pipeline import compile_file

    print(format_equations(compile_file(args.model, args.model_name)))
    return 0


def _compile(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .codegen import compile_system, write_files
    from .diagnostics import Diagnostic
    from .pipeline import compile_file

    if args.main and args.target in ("python", "fmu"):
        raise BgcError([Diagnostic("--main writes the C simulation driver: use it with --target c or all", None)])
    if args.fmi_type and args.target != "fmu":
        raise BgcError([Diagnostic("--fmi-type chooses the interfaces of an FMU: use it with --target fmu", None)])
    if args.method and args.target != "fmu":
        raise BgcError([Diagnostic("--method chooses the integrator of an FMU's co-simulation: use it with --target "
                                   "fmu (the C driver takes --method when it runs)", None)])
    if args.target == "fmu":
        return _compile_fmu(args)
    if args.output:
        check_directory(args.output, "-o")
    system = compile_file(args.model, args.model_name)
    files = compile_system(system, args.target, main=args.main)
    directory = Path(args.output) if args.output else Path("generated") / Path(next(iter(files))).stem
    written = write_files(directory, files)
    for name in sorted(files):
        state = "wrote" if name in written else "unchanged"
        print(f"{state} {(directory / name).as_posix()}")
    return 0


def _compile_fmu(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .fmi import export_fmu, fmi2_headers
    from .pipeline import compile_file

    fmi2_headers()  # fails at once, before the model is compiled, if fmpy is missing
    if args.output:
        check_directory(args.output, "-o")
    path, written = export_fmu(compile_file(args.model, args.model_name), Path(args.output or "."),
                               args.fmi_type or "both", method=args.method or contract.NATIVE_METHODS[0].name)
    print(f"{'wrote' if written else 'unchanged'} {path.as_posix()}")
    return 0


def _assignments(items: Sequence[str], option: str = "--set") -> dict[str, float]:
    """``--set NAME=VALUE`` options (or ``option``'s) as numbers; a value that is not a finite number is
    refused before any work (``inf``, ``nan``, ``1e999``: a parameter of a model is a finite double)."""
    from .simulate import SimulationError

    values = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            values[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name.strip():
            raise SimulationError(f"{option} expects NAME=VALUE with a number, got '{item}'")
        if not math.isfinite(values[name.strip()]):
            raise SimulationError(f"{option} {item}: the value of '{name.strip()}' must be a finite number")
    return values


def _input_sources(items: Sequence[str]) -> dict:
    """``--input NAME=VALUE|NAME=FILE.csv`` -> name -> a constant or an InputTable."""
    from .inputs import read_table
    from .simulate import SimulationError

    sources: dict = {}
    for item in items:
        name, sep, value = (part.strip() for part in item.partition("="))
        if not sep or not name or not value:
            raise SimulationError(f"--input expects NAME=VALUE or NAME=FILE.csv, got '{item}'")
        try:
            sources[name] = float(value)
        except ValueError:
            sources[name] = read_table(value)
    return sources


def _simulate(args: argparse.Namespace) -> int:
    from .api import compile_overridable, load_compiled
    from .progress import ProgressBar
    from .report import print_run
    from .simulate import SimulationError, simulate

    if args.out:
        check_writable(args.out, "--out")
    if args.plot:
        check_writable(args.plot, "--plot")
        _check_plotting()
    parameters = _assignments(args.set)
    compiled = load_compiled(compile_overridable(args.model, args.model_name, parameters), args.backend)
    check_variables(compiled, args.vars or (), "--vars")
    bar = ProgressBar()  # on a terminal only
    span = args.t_end - args.t_start

    def progress(t: float) -> None:
        bar.update((t - args.t_start) / span if span > 0 else 1.0, f"t = {t:.6g} / {args.t_end:g} s")

    try:
        result = simulate(compiled, args.t_end, parameters=parameters, inputs=_input_sources(args.input),
                          initial=_assignments(args.init, "--init"), t_start=args.t_start, method=args.method,
                          rtol=args.rtol, atol=args.atol, points=args.points,
                          progress=progress if bar.shown else None,
                          **({} if args.max_steps is None else {"max_steps": args.max_steps}))
    except SimulationError as error:  # a failed or interrupted run: keep what it computed, then report
        bar.close()
        if args.out and error.partial is not None and len(error.partial.t):
            error.partial.to_csv(args.out, args.vars, _units(compiled))
            print(f"wrote {args.out} (up to t = {error.partial.t[-1]:.9g} s, where the run stopped)")
        raise
    bar.close()
    print_run(result, args.vars)
    if args.out:
        result.to_csv(args.out, args.vars, _units(compiled))
        print(f"wrote {args.out}")
    if args.plot:
        from .plot import plot_run

        plot_run(result, args.plot, args.vars, _units(compiled))
        print(f"wrote {args.plot}")
    return 0


def _units(compiled) -> dict[str, str]:
    """The unit of each state, output and input that has one, by name: the CSV header, the axes of a plot."""
    tables = ((compiled.STATE_NAMES, compiled.STATE_UNITS), (compiled.OUTPUT_NAMES, compiled.OUTPUT_UNITS),
              (compiled.INPUT_NAMES, compiled.INPUT_UNITS))
    return {name: unit for names, units in tables for name, unit in zip(names, units, strict=True) if unit}


# ---- checks before any work: the command line keeps its promise ----------------------------------


def _usage_error(message: str) -> BgcError:
    from .diagnostics import Diagnostic

    return BgcError([Diagnostic(message, None)])


def _check_span(args: argparse.Namespace) -> None:
    """--t-end after the start (--t-start, or 0)."""
    start = getattr(args, "t_start", 0.0)
    if not args.t_end > start:
        raise _usage_error(f"--t-end must be after the start time {start:g} s, got {args.t_end:g}")


def _check_plotting() -> None:
    """--plot needs matplotlib: said before the model is compiled and simulated, not after."""
    import importlib.util

    if importlib.util.find_spec("matplotlib") is None:
        raise _usage_error("--plot needs matplotlib: pip install 'bgc[plot]'")


def check_writable(path: str, option: str) -> None:
    """A file ``option`` will write: its directory exists and is writable, and it is no directory."""
    from pathlib import Path

    target = Path(path)
    folder = target.parent
    if target.is_dir():
        raise _usage_error(f"{option} {path}: is a directory")
    if not folder.is_dir():
        raise _usage_error(f"{option} {path}: cannot write there, '{folder.as_posix()}' is not a directory")
    if not os.access(folder, os.W_OK) or (target.exists() and not os.access(target, os.W_OK)):
        raise _usage_error(f"{option} {path}: not writable")


def check_directory(path: str, option: str) -> None:
    """A directory ``option`` will write into (created if missing): no file in the way, writable."""
    from pathlib import Path

    target = Path(path)
    existing = next(p for p in (target, *target.parents) if p.exists() or p == Path(p.anchor or "."))
    if existing.exists() and not existing.is_dir():
        raise _usage_error(f"{option} {path}: cannot write there, '{existing.as_posix()}' is not a directory")
    if existing.exists() and not os.access(existing, os.W_OK):
        raise _usage_error(f"{option} {path}: not writable")


def check_variables(compiled, names: Sequence[str], option: str) -> None:
    """Every name is a variable of a run of ``compiled``: t, a state, output, mode or input."""
    from .suggest import unknown

    known = (*compiled.STATE_NAMES, *compiled.OUTPUT_NAMES, *compiled.MODE_NAMES, *compiled.INPUT_NAMES)
    for name in names:
        if name != "t" and name not in known:
            raise _usage_error(f"{option}: {unknown('variable', name, known)}")


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from .cli_analysis import ANALYSIS_HANDLERS
    from .cli_sweep import SWEEP_HANDLERS

    handlers = {"check": _check, "causality": _causality, "equations": _equations, "compile": _compile,
                "simulate": _simulate, "draw": _draw, **ANALYSIS_HANDLERS, **SWEEP_HANDLERS}
    try:
        if getattr(args, "t_end", None) is not None:
            _check_span(args)
        return handlers[args.command](args)
    except OSError as error:  # a file that could not be read or written after all the checks
        sys.stderr.write(f"bgc: error: {error.filename or ''}{': ' if error.filename else ''}"
                         f"{error.strerror or error}\n")
        return EXIT_USER_ERROR
    except BgcError as error:
        sys.stderr.write(render_all(error, getattr(error, "sources", {})))
        return EXIT_USER_ERROR
    except RecursionError:  # the front end's limits keep each expression shallow; this is the last guard
        sys.stderr.write("bgc: error: the model nests expressions too deeply for bgc to process (deeper than "
                         "Python's recursion limit)\n1 error generated.\n")
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        sys.stderr.write("bgc: interrupted\n")
        return 130
    except BrokenPipeError:  # `bgc ... | head`: the reader left; say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
