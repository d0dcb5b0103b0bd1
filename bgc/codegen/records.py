"""The records of a RenderContext: only strings, ints, bools, tuples and other records.

They are what templates see: every expression already printed, every name already an
identifier, every comment already worded.  Field names are the templates' vocabulary; each
template lists the ones it uses in its opening comment.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from .banded import BandOrder

__all__ = [
    "Quantity", "Read", "Line", "Result", "Entry", "AssignStep", "LinearSolve", "NewtonSolve", "Step",
    "Body", "EventInfo", "ActionCode", "EventCode", "Helpers", "FunctionCode", "StatusCode", "Sparsity",
    "RenderContext", "RuntimeContext", "DriverContext",
    "FmiVariable", "FmiUnknown", "FmiCategory", "FmiUnit", "FmiContext",
]


@dataclass(frozen=True)
class Quantity:
    """A named entry of the model's tables: a state, parameter, mode, constant or output."""

    name: str  # the flat model name, e.g. "tank1.C1.q"
    ident: str  # its identifier in generated code, e.g. "tank1__C1__q"
    index: int
    macro: str  # the C index macro, e.g. "SHUNT_MOTOR_X_tank1__C1__q"
    name_literal: str  # string literals in the target language
    unit_literal: str
    description_literal: str
    value: str  # printed default value (parameters) or initial value (modes); "" otherwise
    comment: str
    definition_literal: str = ""  # constants: their definition as a string literal
    derivative_unit_literal: str = ""  # states: the unit of their time derivative (or None)


@dataclass(frozen=True)
class Read:
    """``ident = source`` at the top of a function (a state, parameter, constant or mode)."""

    ident: str
    source: str
    comment: str


@dataclass(frozen=True)
class Line:
    """One assignment: a sorted step or a CSE temporary."""

    target: str
    code: str
    comment: str


@dataclass(frozen=True)
class Result:
    """``out[index] = code``."""

    index: str
    code: str
    comment: str


@dataclass(frozen=True)
class Entry:
    """One element of a flattened (row-major) matrix or vector of a C block."""

    index: int
    code: str


@dataclass(frozen=True)
class AssignStep:
    target: str
    code: str
    comment: str
    kind: str = "assign"


@dataclass(frozen=True)
class LinearSolve:
    """Solve ``matrix @ targets = vector`` by banded LU with partial pivoting.

    The matrix is stored by rows in a band of ``lower`` subdiagonals and ``upper`` superdiagonals
    (pivoting's fill included): entry (i, j) at ``i * (lower + upper + 1) + j - i + lower`` of an
    array of ``cells`` doubles, zero where no ``matrix`` entry sets it; a dense block has
    ``lower = upper = size - 1``."""

    comment: str
    size: int
    targets: tuple[str, ...]
    unpack: str  # Python: "z1, z2" or "z1,"
    temporaries: tuple[Line, ...]
    lower: int
    upper: int
    cells: int
    matrix: tuple[Entry, ...]  # the nonzero entries, at their place in the band
    vector: tuple[Entry, ...]  # the nonzero entries of the right-hand sides (column c, row i at c * size + i)
    columns: int  # right-hand sides, one factorisation
    vector_cells: int  # size * columns
    origin_literal: str  # the block, for the error raised where it is singular
    status: str  # C: what a function returns where the block is singular
    unrolled: tuple[str, ...] = ()  # a small block: the LU written out (lines, indented relative to the block)
    kind: str = "linear"


@dataclass(frozen=True)
class NewtonSolve:
    """Find ``targets`` with ``residuals == 0`` by Newton's method with the analytic Jacobian.

    ``inner`` (a torn loop's forward substitution) is evaluated in every iteration, before the
    temporaries, the residuals and the Jacobian; each step solves a dense (banded) linear system
    laid out as in ``LinearSolve``."""

    comment: str
    size: int
    targets: tuple[Line, ...]  # target = initial guess
    unpack: str  # Python: "z1, z2" or "z1,"
    inner: tuple[Line, ...]  # evaluated in every iteration
    temporaries: tuple[Line, ...]  # evaluated in every iteration
    lower: int
    upper: int
    cells: int
    matrix: tuple[Entry, ...]  # the Jacobian, band layout
    residuals: tuple[Entry, ...]
    origin_literal: str
    status: str  # C: what a function returns where the Jacobian is singular ...
    status_newton: str  # ... or where the iteration does not converge
    kind: str = "newton"


Step = AssignStep | LinearSolve | NewtonSolve


@dataclass(frozen=True)
class Body:
    """Everything one generated function computes, in order."""

    void: tuple[str, ...]  # C: arguments the function does not use, cast to void
    needs_constants: bool
    states: tuple[Read, ...]
    parameters: tuple[Read, ...]
    constants: tuple[Read, ...]
    modes: tuple[Read, ...]
    steps: tuple[Step, ...]
    unused: tuple[str, ...]  # C: block results this function does not read, cast to void
    temporaries: tuple[Line, ...]
    results: tuple[Result, ...]
    # C, large models only: the body split into static helper functions (each a Body of its own,
    # with loads and stores), so that no C function grows past a size cc -O2 handles quickly
    parts: tuple[Body, ...] = ()
    n_work: int = 0  # the work array bgc_w[] through which a part passes values to later parts
    part_parameters: str = ""  # the parameter list of each part
    call_arguments: str = ""  # the arguments the function passes to each of its parts
    loads: tuple[Read, ...] = ()  # a part: values of earlier parts, read from bgc_w[]
    stores: tuple[Line, ...] = ()  # a part: bgc_w[k] = value, for later parts
    inputs: tuple[Read, ...] = ()  # the inputs it reads from u (after the states)


@dataclass(frozen=True)
class EventInfo:
    index: int
    direction: int
    trigger_literal: str
    description_literal: str
    comment: str
    branch: int = -1  # a switching surface: the index of the mode holding its side (else -1)


@dataclass(frozen=True)
class ActionCode:
    array: str  # "x" (reinit) or "modes"
    index: str
    code: str
    comment: str


@dataclass(frozen=True)
class EventCode:
    index: int
    comment: str
    guard: str  # printed condition; "" if the event has no guard
    actions: tuple[ActionCode, ...]


@dataclass(frozen=True)
class Helpers:
    """The generated helper functions a file needs (``bgc.functions``), and whether it solves linear systems."""

    definitions: tuple[str, ...]  # the text of each helper function, in the order of the table
    solve: bool


@dataclass(frozen=True)
class FunctionCode:
    """One function of the compiled-model contract (``bgc.contract``), printed for the target."""

    name: str
    signature: str  # C: the prototype without ';'; Python: "rhs(t, x, p, modes)"
    summary: str  # one line for the comment above its declaration


@dataclass(frozen=True)
class StatusCode:
    """A status code of the C functions: ``<PREFIX>_<name> value`` and what it means."""

    name: str
    value: int
    text: str


@dataclass(frozen=True)
class Sparsity:
    """The (row, column) entries each analytic Jacobian may make nonzero (empty without them)."""

    jacobian: tuple[tuple[int, int], ...]  # A = d rhs / d x
    input_jacobian: tuple[tuple[int, int], ...]  # B = d rhs / d u
    output_jacobian: tuple[tuple[int, int], ...]  # C = d outputs / d x
    output_input_jacobian: tuple[tuple[int, int], ...]  # D = d outputs / d u


@dataclass(frozen=True)
class RenderContext:
    target: str
    prefix: str
    macro_prefix: str
    header_lines: tuple[str, ...]
    contract_version: int
    functions: tuple[FunctionCode, ...]  # the target's functions, in the contract's order
    signature: Mapping[str, str]  # function name -> FunctionCode.signature (read-only)
    exports: tuple[str, ...]  # Python: the module's __all__
    statuses: tuple[StatusCode, ...]
    block_status: int  # a block's failure is its status kind plus this times (1 + the block's number)
    n_states: int
    n_inputs: int
    n_parameters: int
    n_modes: int
    n_constants: int
    n_outputs: int
    n_events: int
    model_literal: str
    description_literal: str
    source_path_literal: str
    sha256_literal: str
    version_literal: str
    states: tuple[Quantity, ...]
    inputs: tuple[Quantity, ...]  # definition_literal: the declared default
    parameters: tuple[Quantity, ...]
    modes: tuple[Quantity, ...]
    constants: tuple[Quantity, ...]
    outputs: tuple[Quantity, ...]
    events: tuple[EventInfo, ...]
    n_time_events: int
    jacobian_analytic: bool
    sensitivities_analytic: bool  # B, C, D analytic (else central differences), as A for compiled systems
    jacobian_sparsity: tuple[str, ...]
    sparsity: Sparsity
    fd_size: int  # C: size of the finite-difference work arrays (>= 1, states, inputs and outputs)
    newton_tolerance: str
    newton_iterations: int
    singular_pivot: str  # the LU's singularity test (relative to each row's largest entry)
    branch_band: str  # update_branches: a surface nearer zero than this keeps its held side
    branch_iterations: int  # ... re-read at most this often
    blocks: tuple[str, ...]  # string literals: the description of each linear or Newton block
    helpers: Helpers
    vector_helpers: Helpers  # Python: helpers of the vectorised functions
    constants_body: Body
    default_inputs: Body
    x0: Body
    rhs: Body
    outputs_body: Body
    jacobian: Body
    input_jacobian: Body  # B; these three: empty bodies without an analytic Jacobian
    output_jacobian: Body  # C
    output_input_jacobian: Body  # D
    events_body: Body
    guards: Body
    apply_event: Body
    event_codes: tuple[EventCode, ...]
    time_events: Body
    n_periodic_events: int
    periodic_events: Body  # results: period, offset, period, offset, ...
    rhs_vectorized: Body | None
    outputs_vectorized: Body | None
    split: bool = False  # C: some function bodies are split into parts (large models)
    name_tables: bool = False  # C: the name functions index arrays (a switch of 10^4 cases is slow to compile)


@dataclass(frozen=True)
class RuntimeContext:
    """What ``c/runtime.c.j2`` needs (it includes the integrator, which reads the first three)."""

    prefix: str
    macro_prefix: str
    statuses: tuple[StatusCode, ...]
    chatter_events: int
    chatter_window: str
    exit_failure: int
    exit_chatter: int
    exit_stopped: int


@dataclass(frozen=True)
class DriverContext:
    """What ``c/main.c.j2`` needs besides the model's C context: the driver's own settings, printed."""

    program_literal: str  # C string literal: the program name in messages, e.g. "clutch_main"
    header_lines: tuple[str, ...]  # comment lines at the top of the file
    usage_lines: tuple[str, ...]  # C string literals, one per line of --help (each ends with \n)
    t_end: str  # default end time (C double literal)
    output_intervals: str  # default output interval is (t_end - t_start) / this
    rtol: str
    atol: str
    max_output_rows: str  # a larger --t-end / --dt ratio is refused
    chatter_events: int  # more events than this ...
    chatter_window: str  # ... within this fraction of t_end - t_start is chattering
    exit_failure: int  # the model or the integrator failed
    exit_usage: int  # bad command line (also an unknown parameter)
    exit_chatter: int
    band: BandOrder  # the states' band order for RODAS4 (bgc.codegen.banded)
    max_steps: int  # the default step budget (--max-steps)
    csv_columns: tuple[str, ...] = ()  # C string literals: the CSV header's columns, "t [s]", "omega [rad/s]", ...


@dataclass(frozen=True)
class FmiVariable:
    """One ScalarVariable of modelDescription.xml; text already escaped for an XML attribute, "" for absent."""

    index: int  # 1-based position in ModelVariables (what ModelStructure refers to)
    name: str
    value_reference: int
    causality: str
    variability: str
    initial: str  # "" for none (inputs)
    description: str
    start: str  # printed float
    unit: str
    derivative: int  # the index of the state this is the derivative of (0: none)
    reinit: bool  # a state an event may re-initialise (model exchange)


@dataclass(frozen=True)
class FmiUnknown:
    """An Unknown of ModelStructure: a variable's index and, if known, what it depends on."""

    index: int
    has_dependencies: bool
    dependencies: str  # space-separated indices ("" with has_dependencies: depends on none)


@dataclass(frozen=True)
class FmiUnit:
    """A Unit of UnitDefinitions: its name (XML attribute text) and its BaseUnit's attributes in order,
    (attribute, printed number) pairs; ``has_base`` is false for a unit FMI cannot write in base units."""

    name: str
    has_base: bool
    base: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class FmiCategory:
    name: str
    description: str


@dataclass(frozen=True)
class FmiContext:
    """What ``fmi/fmi2.c.j2`` and ``fmi/modelDescription.xml.j2`` need besides the model's C context."""

    header_lines: tuple[str, ...]  # comment lines at the top of the C file
    model_name: str  # XML attribute text from here to ``variables``
    model_identifier: str  # the C prefix: file names and the library
    description: str
    guid: str
    generation_tool: str
    model_exchange: bool
    co_simulation: bool
    n_event_indicators: int
    source_files: tuple[str, ...]
    units: tuple[FmiUnit, ...]
    log_categories: tuple[FmiCategory, ...]
    start_time: str
    tolerance: str
    variables: tuple[FmiVariable, ...]
    outputs: tuple[FmiUnknown, ...]
    derivatives: tuple[FmiUnknown, ...]
    initial_unknowns: tuple[FmiUnknown, ...]
    guid_literal: str  # C from here on
    vr_states: int  # the first value reference of each kind of variable; vr_end: one past the last
    vr_derivatives: int
    vr_parameters: int
    vr_constants: int
    vr_outputs: int
    vr_modes: int
    vr_inputs: int
    vr_end: int
    zero_band: str  # |g| below this is zero for a model-exchange event indicator (as in bgc.simulate)
    rtol: str  # co-simulation: the relative tolerance if the importer gives none
    atol_per_rtol: str  # co-simulation: atol = rtol * this
    chatter_events: int  # more events than this ...
    chatter_window: str  # ... within this fraction of the simulated span is chattering
    method: str  # the co-simulation's integrator: a name of contract.NATIVE_METHODS
    band: BandOrder  # the states' band order for RODAS4 (bgc.codegen.banded)
