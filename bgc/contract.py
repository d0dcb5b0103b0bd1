"""What a compiled bgc model is: one contract for the generated Python, the C, their loaders and the FMU.

FMI keeps what an FMU is in one header that every FMU and every importer compiles against; bgc
keeps what a compiled model is here.  ``FUNCTIONS`` is the function table: each function's name,
its arguments in order (which are arrays, of which length, read or written), what it returns and
in which targets it exists.  ``METADATA`` are the module-level names of the generated Python
module (and of ``bgc.build.CModel``), ``Status`` the status codes of the C functions and the
exceptions the Python side raises for them, ``CompiledModel`` the protocol both backends satisfy.
The code generator prints the declarations of both targets from this table (through the codegen
context), ``bgc.build`` derives the ctypes signatures and the ``CModel`` methods from it, the
loaders check a module against it (``CONTRACT_VERSION``), and ``bgc.simulate`` and the analyses
call only what it names.  Adding an argument is one edit here and the templates' bodies.

``RESERVED_NAMES`` and ``RESERVED_PREFIXES`` are every identifier the generated code and the FMU
glue emit besides the model's own, so that a user's name can be checked against them.

This is a bottom-floor module: it imports nothing of bgc but ``bgc.ode`` (for a type only), and no
third-party library, so that ``import bgc`` stays light.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:  # the only module of bgc this one uses, for a type: importing the contract loads no sympy
    from . import ode

__all__ = [
    "CONTRACT_VERSION", "BLOCK_STATUS", "Status", "split_status", "Argument", "Function", "FUNCTIONS", "FUNCTION",
    "PYTHON_FUNCTIONS", "C_FUNCTIONS", "METADATA", "ARGUMENT_NAMES", "RESERVED_NAMES", "RESERVED_PREFIXES",
    "CompiledModel", "NativeMethod", "NATIVE_METHODS", "NATIVE_METHOD", "NATIVE_ALIAS", "native_method",
    "sizes", "missing_names", "c_parameter", "c_declaration", "python_signature",
]

#: bumped whenever a function, an argument or a metadata name changes: a loader refuses a module
#: generated for another version (``CONTRACT_VERSION`` in the module, ``<PREFIX>_CONTRACT_VERSION`` in C)
CONTRACT_VERSION = 5


#: a failure inside block number k (a linear or Newton block: an algebraic loop, a mass matrix) is
#: reported as its kind plus BLOCK_STATUS * (1 + k), so that the caller can name the block
#: (``<PREFIX>_STATUS_KIND``, ``<PREFIX>_STATUS_BLOCK`` and ``block_description`` in C)
BLOCK_STATUS = 16


class Status(IntEnum):
    """What a C function returning a status gives (plus a block's code, ``BLOCK_STATUS``); the
    Python target raises the exception instead."""

    OK = 0
    ERROR_SINGULAR = 1
    ERROR_NEWTON = 2
    ERROR_EVENT = 3

    @property
    def text(self) -> str:
        return _STATUS_TEXT[self]

    @property
    def failure(self) -> str:
        """How the exception's message says it, after the block's description: ``<block>: <failure> at t = ...``
        (the generated Python module's words)."""
        return _STATUS_FAILURE[self]

    @property
    def exception(self) -> str:
        """The exception the Python target raises (a dotted name: ``numpy.linalg.LinAlgError``)."""
        return _STATUS_EXCEPTION[self]


_STATUS_TEXT = {
    Status.OK: "success",
    Status.ERROR_SINGULAR: "a linear system of the model is singular",
    Status.ERROR_NEWTON: "an algebraic loop's Newton iteration did not converge",
    Status.ERROR_EVENT: "no event with that number",
}
def split_status(status: int) -> tuple[Status, int | None]:
    """The kind of a C status and the number of the block that failed (None: no block)."""
    kind, block = Status(status % BLOCK_STATUS), status // BLOCK_STATUS - 1
    return kind, (block if block >= 0 else None)


_STATUS_FAILURE = {Status.OK: "", Status.ERROR_SINGULAR: "singular linear system",
                   Status.ERROR_NEWTON: "Newton iteration did not converge", Status.ERROR_EVENT: "no such event"}
_STATUS_EXCEPTION = {Status.OK: "", Status.ERROR_SINGULAR: "numpy.linalg.LinAlgError",
                     Status.ERROR_NEWTON: "ArithmeticError", Status.ERROR_EVENT: "IndexError"}

#: the counts an array's length is made of, with the C size macro of each (``<PREFIX>_N_STATES``)
COUNTS = {"states": "N_STATES", "inputs": "N_INPUTS", "parameters": "N_PARAMETERS", "modes": "N_MODES",
          "constants": "N_CONSTANTS", "outputs": "N_OUTPUTS", "events": "N_EVENTS", "time_events": "N_TIME_EVENTS",
          "periodic_events": "N_PERIODIC_EVENTS"}


@dataclass(frozen=True)
class Argument:
    """One argument of a generated function.

    ``kind``: ``time`` (a double), ``event`` / ``index`` (an int), ``in`` (an array the function
    reads), ``inout`` (an array it updates in place: C only; the Python target returns new arrays),
    ``out`` (the array it writes: C only; the Python target returns it).  ``size`` is the array's
    length as a product of counts (``("states", "states")`` for the Jacobian; ``periodic_events``
    counts two numbers per periodic event)."""

    name: str
    kind: str
    size: tuple[str, ...] = ()

    @property
    def array(self) -> bool:
        return self.kind in ("in", "inout", "out")


@dataclass(frozen=True)
class Function:
    """One function of a compiled model.

    ``returns``: ``void``, ``status`` (a ``Status`` in C; the Python target raises instead), ``int``
    or ``name`` (a ``const char *`` in C).  ``python``/``c``: in which targets it exists.
    ``python_result``: how the Python side returns ``out`` (``array``, ``matrix`` of the two
    counts of its size, ``tuple``, ``state_and_modes`` for ``apply_event``, ``modes`` for
    ``update_branches``)."""

    name: str
    arguments: tuple[Argument, ...]
    returns: str
    summary: str
    python: bool = True
    c: bool = True
    python_result: str = "array"

    @property
    def argument_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.arguments)

    @property
    def python_arguments(self) -> tuple[str, ...]:
        """The arguments of the Python function: no ``out`` (it is the result)."""
        return tuple(a.name for a in self.arguments if a.kind != "out")

    @property
    def out(self) -> Argument | None:
        return next((a for a in self.arguments if a.kind == "out"), None)


def _time() -> Argument:
    return Argument("t", "time")


def _in(name: str, *size: str) -> Argument:
    return Argument(name, "in", size)


def _out(*size: str) -> Argument:
    return Argument("out", "out", size)


#: the arguments of every function of the state: time, state, inputs, parameters, modes (then ``out``)
STATE_ARGUMENTS = (_time(), _in("x", "states"), _in("u", "inputs"), _in("p", "parameters"), _in("modes", "modes"))


def _state_function(name: str, size: tuple[str, ...], summary: str, result: str = "array") -> Function:
    return Function(name, STATE_ARGUMENTS + (_out(*size),), "status", summary, python_result=result)


def _parameter_function(name: str, size: tuple[str, ...], summary: str, result: str = "array") -> Function:
    return Function(name, (_in("p", "parameters"), _out(*size)), "void", summary, python_result=result)


def _name_function(kind: str) -> Function:
    return Function(f"{kind}_name", (Argument("index", "index"),), "name",
                    f"the flat model name of the {kind} with this index, or a null pointer out of range",
                    python=False)


FUNCTIONS: tuple[Function, ...] = (
    Function("default_parameters", (_out("parameters"),), "void", "every parameter at its default value"),
    Function("initial_modes", (_out("modes"),), "void", "the modes at the start of a simulation"),
    Function("default_inputs", (_time(), _in("p", "parameters"), _out("inputs")), "void",
             "every input at its declared default (an expression of t and the parameters)"),
    _parameter_function("constants", ("constants",), "the parameter-derived constants", "tuple"),
    _parameter_function("x0", ("states",), "the initial state"),
    _state_function("rhs", ("states",), "the time derivative dx/dt at (t, x)"),
    _state_function("outputs", ("outputs",), "the outputs at (t, x)"),
    _state_function("jacobian", ("states", "states"), "the Jacobian d rhs / d x (A), row-major: "
                    "out[N_STATES * i + j] = d der(x_i) / d x_j", "matrix"),
    _state_function("input_jacobian", ("states", "inputs"), "d rhs / d u (B), row-major: "
                    "out[N_INPUTS * i + j] = d der(x_i) / d u_j", "matrix"),
    _state_function("output_jacobian", ("outputs", "states"), "d outputs / d x (C), row-major: "
                    "out[N_STATES * i + j] = d y_i / d x_j", "matrix"),
    _state_function("output_input_jacobian", ("outputs", "inputs"), "d outputs / d u (D), row-major: "
                    "out[N_INPUTS * i + j] = d y_i / d u_j", "matrix"),
    _state_function("events", ("events",), "the event indicators: event k happens where out[k] crosses zero in "
                    "the direction of event_direction(k)"),
    _state_function("guards", ("events",), "1.0 where an event's guard holds, else 0.0"),
    Function("apply_event", (Argument("event", "event"), _time(), Argument("x", "inout", ("states",)),
                             _in("u", "inputs"), _in("p", "parameters"), Argument("modes", "inout", ("modes",))),
             "status",
             "apply event number `event` in place (only if its guard holds; the actions use the values before it)",
             python_result="state_and_modes"),
    Function("event_direction", (Argument("event", "event"),), "int",
             "+1 rising, -1 falling, 0 either direction (also for an unknown event)", python=False),
    Function("event_branch", (Argument("event", "event"),), "int",
             "the mode holding the side of event `event`'s switching surface (EVENT_BRANCHES), or -1: one of the "
             "model's own events (also for an unknown event)", python=False),
    Function("update_branches", STATE_ARGUMENTS[:-1] + (Argument("modes", "inout", ("modes",)),), "status",
             "re-read every held branch from the state in place, after an event instant and at the start: the "
             "side of each switching surface (EVENT_BRANCHES) farther than BRANCH_BAND from zero, until none changes",
             python_result="modes"),
    _parameter_function("time_events", ("time_events",), "the instants of known discontinuities, in declaration "
                        "order"),
    _parameter_function("periodic_events", ("periodic_events",), "periodic discontinuities: out[2k] = period, "
                        "out[2k + 1] = offset of the k-th", "periods"),
    Function("block_description", (Argument("block", "index"),), "name",
             "the description of block number `block` (what a failure names), or a null pointer out of range",
             python=False),
    _name_function("state"),
    _name_function("input"),
    _name_function("parameter"),
    _name_function("mode"),
    _name_function("output"),
)

FUNCTION = {f.name: f for f in FUNCTIONS}
PYTHON_FUNCTIONS = tuple(f for f in FUNCTIONS if f.python)
C_FUNCTIONS = tuple(f for f in FUNCTIONS if f.c)
#: Python only: vectorised twins of rhs and outputs (x of shape (n, k), t of shape (k,)), with the
#: same arguments, and the upper-case aliases of time_events and periodic_events
VECTORIZED = {"rhs_vectorized": "rhs", "outputs_vectorized": "outputs"}
PYTHON_EXTRAS = (*VECTORIZED, "TIME_EVENTS", "PERIODIC_EVENTS")

#: the module-level names of the generated Python module that describe the model (a CModel copies them)
METADATA: tuple[tuple[str, str], ...] = (
    ("CONTRACT_VERSION", "the version of this contract the module was generated for"),
    ("MODEL_NAME", "the model's name"),
    ("MODEL_DESCRIPTION", "its description string"),
    ("SOURCE_PATH", "the .bg file, as given to the compiler"),
    ("SOURCE_SHA256", "the sha256 of that file"),
    ("BGC_VERSION", "the version of bgc that generated the module"),
    ("STATE_NAMES", "the states, in the order of x"),
    ("STATE_UNITS", "their units (None: none declared)"),
    ("DERIVATIVE_UNITS", "the units of their time derivatives, the entries of rhs() (a state's unit per second)"),
    ("STATE_DESCRIPTIONS", "what each state is"),
    ("INPUT_NAMES", "the inputs, in the order of u"),
    ("INPUT_DEFAULTS", "the declared default of each input, as written (an expression of t and the parameters)"),
    ("INPUT_UNITS", "their units"),
    ("INPUT_DESCRIPTIONS", "their descriptions"),
    ("PARAMETER_NAMES", "the tunable parameters, in the order of p"),
    ("PARAMETER_DEFAULTS", "name -> default value"),
    ("PARAMETER_UNITS", "their units"),
    ("PARAMETER_DESCRIPTIONS", "their descriptions"),
    ("MODE_NAMES", "the modes, in the order of modes"),
    ("MODE_INITIAL", "their values at the start"),
    ("MODE_DESCRIPTIONS", "their descriptions"),
    ("CONSTANT_NAMES", "the derived parameters, in the order of constants(p)"),
    ("CONSTANT_DEFINITIONS", "the definition of each derived parameter, as written in the model"),
    ("OUTPUT_NAMES", "the outputs, in the order of outputs()"),
    ("OUTPUT_UNITS", "their units"),
    ("OUTPUT_DESCRIPTIONS", "their descriptions"),
    ("EVENT_DIRECTIONS", "+1 rising, -1 falling, 0 either, per event"),
    ("EVENT_TRIGGERS", "the trigger of each event as written (rising, falling, crossing, at)"),
    ("EVENT_DESCRIPTIONS", "where each event comes from"),
    ("EVENT_BRANCHES", "per event, the mode holding the side of the switching surface it is (a discontinuous "
     "function of the state held on its branch: the simulator's, not one of the model's events), or -1"),
    ("JACOBIAN_IS_ANALYTIC", "whether jacobian() is analytic (else central finite differences); the input "
     "and output Jacobians are analytic with it in every model the compiler derives"),
    ("JACOBIAN_SPARSITY", "the (row, column) entries jacobian() may make nonzero, or None"),
    ("NEWTON_TOLERANCE", "algebraic loops: Newton stops when every |dz| <= tol * (1 + |z|)"),
    ("NEWTON_MAX_ITERATIONS", "... or fails after this many iterations"),
    ("SINGULAR_PIVOT", "LU of a linear block: a pivot at most this times its row's largest entry is singular"),
    ("BLOCK_DESCRIPTIONS", "what each linear or Newton block is (algebraic loop k through ..., a mass matrix)"),
)

@dataclass(frozen=True)
class NativeMethod:
    """One of bgc's own C integrators (``c/integrator.c.j2``): its name (lower-case, unlike scipy's
    ``LSODA``, ``Radau``, ``BDF``), which is also its number's macro in C (``BGC_METHOD_DOPRI5``),
    and what it is."""

    name: str
    summary: str
    stiff: bool


#: the integrators of the C runtime (``bgc.simulate(..., method=...)``, ``bgc simulate --method``),
#: the standalone driver (``--method``) and the FMU export (``bgc compile --target fmu --method``),
#: numbered in this order in C; the first is the default
NATIVE_METHODS: tuple[NativeMethod, ...] = (
    NativeMethod("dopri5", "Dormand-Prince 5(4), explicit, with its free 4th-order dense output", False),
    NativeMethod("rodas4", "Rosenbrock RODAS4, L-stable (stiff models), 3rd-order dense output", True),
)
NATIVE_METHOD = {m.name: m for m in NATIVE_METHODS}
#: the name that stands for the default native method
NATIVE_ALIAS = "native"


def native_method(name: str) -> int:
    """The number of the native method ``name`` (``native``: the default) in C; ValueError if none."""
    if name == NATIVE_ALIAS:
        return 0
    names = [m.name for m in NATIVE_METHODS]
    if name not in names:
        raise ValueError(f"unknown native method '{name}'; native methods: {', '.join(names)}")
    return names.index(name)


#: the names of every argument of every function
ARGUMENT_NAMES = frozenset(a.name for f in FUNCTIONS for a in f.arguments)

#: locals and helpers the generated code defines next to the model's own names: the C work
#: arrays and loop variables, the Python modules it imports (every other helper, temporary and
#: macro starts with one of RESERVED_PREFIXES or the model's own prefix)
_GENERATED_LOCALS = frozenset({"math", "numpy"})

#: every identifier the generated Python, C and FMU glue emit besides the model's own names: a
#: user's name must not be one of these (nor start with one of RESERVED_PREFIXES).  In C the
#: functions are ``<prefix>_<name>``: those are reserved with the model's prefix.
RESERVED_NAMES = frozenset(f.name for f in FUNCTIONS) | frozenset(PYTHON_EXTRAS) | frozenset(
    name for name, _ in METADATA) | ARGUMENT_NAMES | _GENERATED_LOCALS

#: prefixes of generated helpers and locals (bgc_step, _bgc_solve, bgc_c, BGC_NX), CSE temporaries
#: (cse_0) and the FMI API of the FMU glue (fmi2GetReal); a user's name must not start with one
RESERVED_PREFIXES = ("bgc_", "_bgc", "BGC_", "cse_", "fmi2")


@runtime_checkable
class CompiledModel(Protocol):
    """What ``bgc.simulate`` and the analyses use of a compiled model: the generated Python module
    itself, or ``bgc.build.CModel`` (its C twin).  Arrays are numpy arrays in the orders of the
    ``*_NAMES`` tables."""

    MODEL_NAME: str
    STATE_NAMES: tuple[str, ...]
    INPUT_NAMES: tuple[str, ...]
    PARAMETER_NAMES: tuple[str, ...]
    MODE_NAMES: tuple[str, ...]
    CONSTANT_NAMES: tuple[str, ...]
    OUTPUT_NAMES: tuple[str, ...]
    EVENT_DIRECTIONS: tuple[int, ...]
    EVENT_DESCRIPTIONS: tuple[str, ...]
    JACOBIAN_IS_ANALYTIC: bool

    def default_parameters(self) -> Any: ...
    def initial_modes(self) -> Any: ...
    def default_inputs(self, t, p) -> Any: ...
    def constants(self, p) -> tuple[float, ...]: ...
    def x0(self, p) -> Any: ...
    def rhs(self, t, x, u, p, modes) -> Any: ...
    def outputs(self, t, x, u, p, modes) -> Any: ...
    def jacobian(self, t, x, u, p, modes) -> Any: ...
    def input_jacobian(self, t, x, u, p, modes) -> Any: ...
    def output_jacobian(self, t, x, u, p, modes) -> Any: ...
    def output_input_jacobian(self, t, x, u, p, modes) -> Any: ...
    def events(self, t, x, u, p, modes) -> Any: ...
    def guards(self, t, x, u, p, modes) -> Any: ...
    def apply_event(self, event, t, x, u, p, modes) -> tuple[Any, Any]: ...
    def update_branches(self, t, x, u, p, modes) -> Any: ...
    def time_events(self, p) -> Any: ...
    def periodic_events(self, p) -> Any: ...


def sizes(system: ode.OdeSystem) -> dict[str, int]:
    """Each count of ``COUNTS`` for ``system``."""
    return {"states": len(system.states), "inputs": len(system.inputs), "parameters": len(system.parameters),
            "modes": len(system.modes), "constants": len(system.constants), "outputs": len(system.outputs),
            "events": len(system.events), "time_events": len(system.time_events),
            "periodic_events": len(system.periodic_events)}


def missing_names(namespace: Any) -> list[str]:
    """The names of the contract (functions and metadata) that ``namespace`` lacks, sorted."""
    wanted = {f.name for f in PYTHON_FUNCTIONS} | set(PYTHON_EXTRAS) | {name for name, _ in METADATA}
    return sorted(name for name in wanted if not hasattr(namespace, name))


def c_parameter(argument: Argument) -> str:
    """The C declaration of one argument: ``double t``, ``const double *x``, ``double *out``."""
    if argument.kind == "time":
        return f"double {argument.name}"
    if argument.kind in ("event", "index"):
        return f"int {argument.name}"
    return f"{'const ' if argument.kind == 'in' else ''}double *{argument.name}"


def c_declaration(function: Function, prefix: str) -> str:
    """The C prototype of ``function`` for the model prefix ``prefix`` (without the semicolon)."""
    returns = {"void": "void", "status": "int", "int": "int", "name": "const char *"}[function.returns]
    space = "" if returns.endswith("*") else " "
    return f"{returns}{space}{prefix}_{function.name}({', '.join(c_parameter(a) for a in function.arguments)})"


def python_signature(function: Function, name: str | None = None) -> str:
    """The Python function's name (or ``name``) and parameters: ``rhs(t, x, u, p, modes)``."""
    return f"{name or function.name}({', '.join(function.python_arguments)})"
