"""Algebraic loops are torn: resistive ladders and grids agree with a nodal analysis of the circuit.

The references here do not use causality: a circuit's node voltages from Kirchhoff's current law,
solved by numpy (``ladder_reference``, ``grid_reference``).  bgc's derivatives (the capacitor
currents) must agree with them to 1e-9 relative through both backends (the tearing and the LU
are exact up to rounding, which stays near 1e-15 for these well-conditioned networks); the two
backends, which run the same LU, agree to 1e-12.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy

from benchmarks import families
from bgc import build, ode
from bgc.causality import assign_causality
from bgc.elaborate import load_text
from bgc.equations import derive
from bgc.equations.loops import LoopContext, sort_equations
from bgc.equations.model import Equation
from bgc.equations.tearing import affine_system, tear
from bgc.expr import symbol


def compiled(text: str, name: str) -> ode.OdeSystem:
    return derive(assign_causality(load_text(text, f"{name}.bg")))


def parameters(backend) -> dict[str, float]:
    return dict(zip(backend.PARAMETER_NAMES, backend.default_parameters(), strict=True))


# ---- the references: nodal analysis --------------------------------------------------------


def ladder_reference(n: int, p: dict[str, float], q: float) -> float:
    """dq/dt of the ladder's capacitor: node voltages v_1 .. v_(n-1) from KCL, v_n = q/C."""
    rs = [p[f"Rs{k}"] for k in range(1, n + 1)]
    rp = [p[f"Rp{k}"] for k in range(1, n + 1)]
    source, v_end = p["U"], q / p["Cl"]
    if n == 1:
        return (source - v_end) / rs[0] - v_end / rp[0]
    g = np.zeros((n - 1, n - 1))
    rhs = np.zeros(n - 1)
    for k in range(n - 1):  # node k + 1: (v_k - v_k+1)/Rs_k+1 = v_k+1/Rp_k+1 + (v_k+1 - v_k+2)/Rs_k+2
        g[k, k] = 1 / rs[k] + 1 / rp[k] + 1 / rs[k + 1]
        if k > 0:
            g[k, k - 1] = -1 / rs[k]
        else:
            rhs[k] += source / rs[0]
        if k < n - 2:
            g[k, k + 1] = -1 / rs[k + 1]
        else:
            rhs[k] += v_end / rs[k + 1]
    v = np.linalg.solve(g, rhs)
    return (v[-1] - v_end) / rs[-1] - v_end / rp[-1]


def grid_reference(n: int, p: dict[str, float], charges: dict[tuple[int, int], float]) -> dict:
    """dq/dt of the grid's corner capacitors: the other node voltages from KCL."""
    corners = {c: charges[c] / p["Cc"] for c in charges}
    nodes = [(i, j) for i in range(1, n + 1) for j in range(1, n + 1)]
    free = [node for node in nodes if node not in corners]
    place = {node: k for k, node in enumerate(free)}
    links = [((i, j), (i + di, j + dj)) for i, j in nodes for di, dj in ((0, 1), (1, 0))
             if i + di <= n and j + dj <= n]
    g, rhs = np.zeros((len(free), len(free))), np.zeros(len(free))
    conductance = 1 / p["R"]
    for a, b in links:
        for here, there in ((a, b), (b, a)):
            if here not in place:
                continue
            g[place[here], place[here]] += conductance
            if there in place:
                g[place[here], place[there]] -= conductance
            else:
                rhs[place[here]] += conductance * corners[there]
    voltage = dict(corners)
    voltage.update(zip(free, np.linalg.solve(g, rhs), strict=True))
    current = {c: 0.0 for c in corners}
    for a, b in links:
        flow = (voltage[a] - voltage[b]) * conductance
        if b in current:
            current[b] += flow
        if a in current:
            current[a] -= flow
    current[(1, 1)] += (p["U"] - voltage[(1, 1)]) / p["Rin"]
    return current


# ---- the ladder and the grid -----------------------------------------------------------------


@pytest.fixture(scope="module", params=[4, 8])
def ladder(request, tmp_path_factory):
    n = request.param
    system = compiled(families.ladder(n), f"ladder_{n}")
    cache = tmp_path_factory.mktemp(f"ladder{n}")
    return n, system, {b: build.load_backend(system, b, cache_dir=cache) for b in ("python", "c")}


def test_ladder_is_one_numeric_block_torn_at_a_few_variables(ladder):
    n, system, _ = ladder
    blocks = [s for s in system.steps if isinstance(s, ode.LinearBlock)]
    assert len(blocks) == 2  # the loop, and for the Jacobian its sensitivity to the one state
    assert blocks[1].origin.text.endswith("its sensitivities to cap.q (implicit function theorem)")
    assert blocks[1].matrix == blocks[0].matrix
    assert len(blocks[0].targets) < 4 * n  # torn: far fewer unknowns than the loop's equations
    decision = next(d for d in system.decisions if d.startswith("algebraic loop 1"))
    assert "tearing variables" in decision and "solved numerically (LU with partial pivoting)" in decision
    assert f"{len(blocks[0].targets)} tearing variables" in decision


def test_ladder_agrees_with_nodal_analysis_through_both_backends(ladder):
    n, _, backends = ladder
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-2.0, 2.0)
        results = {}
        for name, backend in backends.items():
            p = parameters(backend)
            got = backend.rhs(0.3, np.array([q]), [], backend.default_parameters(), backend.initial_modes())
            assert got[0] == pytest.approx(ladder_reference(n, p, q), rel=1e-9, abs=1e-12)
            results[name] = got[0]
        assert results["python"] == pytest.approx(results["c"], rel=1e-12, abs=1e-15)


def test_ladder_with_other_parameter_values(ladder):
    n, _, backends = ladder
    for backend in backends.values():
        p = backend.default_parameters()
        p[backend.PARAMETER_NAMES.index("Rs1")] = 7.5
        p[backend.PARAMETER_NAMES.index(f"Rp{n}")] = 0.02
        values = dict(zip(backend.PARAMETER_NAMES, p, strict=True))
        got = backend.rhs(0.0, np.array([0.4]), [], p, backend.initial_modes())
        assert got[0] == pytest.approx(ladder_reference(n, values, 0.4), rel=1e-9)


@pytest.mark.parametrize("n", [3, 4])
def test_grid_agrees_with_nodal_analysis_through_both_backends(n, tmp_path):
    system = compiled(families.grid(n), f"grid_{n}")
    assert any(isinstance(s, ode.LinearBlock) for s in system.steps)
    rng = np.random.default_rng(n)
    states = [s.name for s in system.states]
    outputs = {}
    for name in ("python", "c"):
        backend = build.load_backend(system, name, cache_dir=tmp_path)
        p = parameters(backend)
        x = rng.uniform(-1.0, 1.0, len(states))
        charges = {tuple(int(k) for k in s.split(".")[0][1:].split("_")): v for s, v in zip(states, x, strict=True)}
        expected = grid_reference(n, p, charges)
        got = backend.rhs(0.0, x, [], backend.default_parameters(), backend.initial_modes())
        for state, value in zip(states, got, strict=True):
            corner = tuple(int(k) for k in state.split(".")[0][1:].split("_"))
            assert value == pytest.approx(expected[corner], rel=1e-9, abs=1e-12)
        outputs[name] = backend.rhs(0.0, np.linspace(-1, 1, len(states)), [], backend.default_parameters(),
                                    backend.initial_modes())
    np.testing.assert_allclose(outputs["python"], outputs["c"], rtol=1e-12, atol=1e-15)


def test_small_ladder_is_solved_symbolically():
    system = compiled(families.ladder(2), "ladder_2")
    assert all(isinstance(s, ode.Assignment) for s in system.steps)
    decision = next(d for d in system.decisions if d.startswith("algebraic loop 1"))
    assert "1 tearing variable " in decision and "solved symbolically" in decision


# ---- the tearing itself -----------------------------------------------------------------------


def _equations(pairs: list[tuple[str, sympy.Expr]]) -> list[Equation]:
    return [Equation(symbol(name), rhs, ode.Origin(name)) for name, rhs in pairs]


def test_tearing_breaks_every_cycle_and_orders_the_rest():
    a, b, c, d, u = (symbol(n) for n in ("a", "b", "c", "d", "u"))
    eqs = _equations([("a", u - b), ("b", 2 * c), ("c", a + d), ("d", 3 * a)])
    torn = tear(eqs)
    assert [eq.target for eq in torn.torn] == [a]  # used by two equations: Cellier's choice
    known = {a}
    for eq in torn.inner:  # forward substitution: every inner equation uses only known quantities
        assert eq.rhs.free_symbols & {a, b, c, d} <= known
        known.add(eq.target)
    system = affine_system(torn)
    # a = u - 2 (a + 3 a) -> 9 a = u
    assert system.rows == ({0: sympy.Integer(9)},) and system.rhs == (u,)


def test_tearing_is_deterministic_and_prefers_open_resistor_inputs_on_ties():
    a, b, u = symbol("a"), symbol("b"), symbol("u")
    eqs = _equations([("a", u - b), ("b", a / 2)])
    assert tear(eqs).variables == (a,)
    assert tear(eqs, preferred={b}).variables == (b,)


def test_a_self_loop_is_torn_at_its_own_variable():
    z, u = symbol("z"), symbol("u")
    torn = tear(_equations([("z", z + (u - z**3))]))
    assert torn.variables == (z,) and torn.inner == ()
    assert affine_system(torn) is None  # nonlinear: a Newton block


def test_sort_equations_numbers_the_loops_and_reports_each_decision():
    a, b, c, d, u = (symbol(n) for n in ("a", "b", "c", "d", "u"))
    eqs = _equations([("a", u - b), ("b", a / 2), ("c", u - d), ("d", c**3)])
    decisions: list[str] = []
    steps = sort_equations(eqs, decisions, LoopContext())
    assert [d.split(" through")[0] for d in decisions] == ["algebraic loop 1", "algebraic loop 2"]
    assert "linear" in decisions[0] and "solved symbolically" in decisions[0]
    assert "nonlinear" in decisions[1] and "Newton iteration on the 1 tearing variable" in decisions[1]
    newton = next(s for s in steps if isinstance(s, ode.NewtonBlock))
    assert len(newton.targets) == 1 and len(newton.inner) == 1


# ---- the analytic Jacobian with blocks -------------------------------------------------------


NONLINEAR_LOOP = """model nl
  param R1 = 1; param R3 = 3; param Cc = 1; param L = 0.5
  Se u = 10
  1 j1; 0 j2; 1 j3
  R r1 = R1
  R r2: f = e^3
  R r3 = R3
  C c = Cc
  I coil = L
  bond u -> j1
  bond j1 -> r1
  bond j1 -> coil
  bond j1 -> j2
  bond j2 -> r2
  bond j2 -> j3
  bond j3 -> r3
  bond j3 -> c
end
"""


def finite_differences(backend, t, x, p, modes, h=1e-6):
    """Central differences: truncation error ~h^2 |f'''|, rounding ~eps/h; about 1e-9 relative here."""
    columns = []
    for j in range(len(x)):
        up, down = x.copy(), x.copy()
        up[j] += h
        down[j] -= h
        columns.append((backend.rhs(t, up, [], p, modes) - backend.rhs(t, down, [], p, modes)) / (2 * h))
    return np.array(columns).T


@pytest.mark.parametrize("text, name", [(families.ladder(4), "ladder_4"), (families.grid(3), "grid_3"),
                                        (NONLINEAR_LOOP, "nl")])
def test_jacobian_with_blocks_is_analytic_and_matches_finite_differences(text, name, tmp_path):
    system = compiled(text, name)
    assert system.jacobian is not None
    assert any(not isinstance(s, ode.Assignment) for s in system.steps)
    rng = np.random.default_rng(7)
    for backend_name in ("python", "c"):
        backend = build.load_backend(system, backend_name, cache_dir=tmp_path)
        assert backend.JACOBIAN_IS_ANALYTIC
        p, modes = backend.default_parameters(), backend.initial_modes()
        for _ in range(3):
            x = rng.uniform(-1.0, 1.0, len(system.states))
            analytic = backend.jacobian(0.1, x, [], p, modes)
            # 1e-6: the tolerance of the central differences (h = 1e-6, smooth right-hand sides)
            np.testing.assert_allclose(analytic, finite_differences(backend, 0.1, x, p, modes), rtol=1e-6, atol=1e-7)


def test_linearize_through_a_numeric_block_equals_the_nodal_analysis():
    from bgc.analysis import linearize

    text = families.ladder(4).replace("param U = 1", "input U = 1")
    system = compiled(text, "ladder_in")
    assert any(isinstance(s, ode.LinearBlock) for s in system.steps)
    lin = linearize(system, ["U"], ["u"], at={"cap.q": 0.3}, u0={"U": 2.0})
    p = {pr.name: pr.value for pr in system.parameters} | {"U": 0.0}
    slope = ladder_reference(4, p, 1.0) - ladder_reference(4, p, 0.0)  # d(dq/dt)/dq, the circuit is linear
    gain = ladder_reference(4, p | {"U": 1.0}, 0.0) - ladder_reference(4, p, 0.0)  # d(dq/dt)/dU
    # A: 1e-12, analytic through the block (implicit function theorem) and exact up to rounding; B: 1e-9,
    # the generated code takes d rhs / d u through a block by central differences (error ~ eps^(2/3))
    assert lin.A[0, 0] == pytest.approx(slope, rel=1e-12)
    assert lin.B[0, 0] == pytest.approx(gain, rel=1e-9)
    assert lin.C[0, 0] == pytest.approx(1 / p["Cl"], rel=1e-12) and lin.D[0, 0] == 0


def test_linearize_through_a_newton_block_matches_finite_differences(tmp_path):
    from bgc.analysis import linearize

    system = compiled(NONLINEAR_LOOP, "nl")
    assert any(isinstance(s, ode.NewtonBlock) for s in system.steps)
    x = np.array([0.4, -0.2])
    lin = linearize(system, [], [], at={"c.q": x[0], "coil.p": x[1]})
    backend = build.load_backend(system, "python", cache_dir=tmp_path)
    expected = finite_differences(backend, 0.0, x, backend.default_parameters(), backend.initial_modes())
    np.testing.assert_allclose(lin.A, expected, rtol=1e-6, atol=1e-8)  # the differences' own accuracy


# ---- a block singular for some parameter values only: a run-time error ----------------------

SINGULAR_LADDER = {"Rs1": 1.0, "Rs2": 1.0, "Rs3": 1.0, "Rs4": 1.0, "Rp1": -1.0, "Rp2": 1.0, "Rp3": -2 / 3}


def test_a_block_singular_for_some_parameters_raises_naming_it_and_the_time(ladder):
    """Negative shunt resistances that make the nodal matrix of ladder 4 singular (its determinant
    is (2 + 1/Rp3)(1 + 1/Rp2) - 1 = 0 with Rp1 = -1): both backends raise the same message."""
    n, _, backends = ladder
    if n != 4:
        return
    messages = set()
    for backend in backends.values():
        p = backend.default_parameters()
        for name, value in SINGULAR_LADDER.items():
            p[backend.PARAMETER_NAMES.index(name)] = value
        with pytest.raises(np.linalg.LinAlgError) as caught:
            backend.rhs(0.25, np.array([0.3]), [], p, backend.initial_modes())
        messages.add(str(caught.value))
    (message,) = messages
    assert message.startswith("algebraic loop 1 through p1, p2, p3, rp1, rp2, rp3, rs1, rs2 and 6 more (26 equations")
    assert message.endswith(": singular linear system at t = 0.25")


def test_the_c_driver_names_the_singular_block(tmp_path):
    import shutil
    import subprocess

    from bgc.codegen import compile_system

    system = compiled(families.ladder(4), "ladder_4")
    files = compile_system(system, "c", main=True)
    for name, text in files.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    compiler = shutil.which("cc") or shutil.which("gcc")
    binary = tmp_path / "ladder_4_main"
    subprocess.run([compiler, "-std=c99", "-O2", "-o", str(binary), str(tmp_path / "ladder_4.c"),
                    str(tmp_path / "ladder_4_main.c"), "-lm"], check=True, capture_output=True)
    settings = [arg for k, v in SINGULAR_LADDER.items() for arg in ("--set", f"{k}={v!r}")]
    run = subprocess.run([str(binary), "--t-end", "1", *settings], capture_output=True, text=True, timeout=60)
    assert run.returncode != 0
    assert "a linear system of the model is singular, in algebraic loop 1 through p1, p2, p3" in run.stderr


# ---- index reduction through the same machinery -----------------------------------------------


def rigid_masses(n: int) -> str:
    """n masses on one 1-junction, pushed by a force and held by a spring: one momentum is the state,
    the others are in derivative causality."""
    lines = ["model rigid", "  param F = 3; param k = 2", "  Se push = F", "  1 v", "  C spring = 1/k",
             "  bond push -> v", "  bond v -> spring"]
    for i in range(1, n + 1):
        lines += [f"  param m{i} = {1 + 0.25 * i}", f"  I mass{i} = m{i}", f"  bond v -> mass{i}"]
    return "\n".join(lines + ["end", ""])


@pytest.mark.parametrize("n", [3, 12])
def test_dependent_storages_are_torn_and_solved_symbolically_or_by_a_mass_matrix_block(n, tmp_path):
    system = compiled(rigid_masses(n), f"rigid{n}")
    blocks = [s for s in system.steps if isinstance(s, ode.LinearBlock)]
    decision = next(d for d in system.decisions if d.startswith("derivative causality"))
    if n == 3:
        assert not blocks and "solved symbolically" in decision
    else:
        assert blocks and "mass-matrix" in decision
    total = sum(1 + 0.25 * i for i in range(1, n + 1))
    for name in ("python", "c"):
        backend = build.load_backend(system, name, cache_dir=tmp_path)
        x = np.array([0.7, 0.4])  # the spring's q and the first mass's momentum (STATE_NAMES order)
        assert list(backend.STATE_NAMES) == ["spring.q", "mass1.p"]
        got = backend.rhs(0.0, x, [], backend.default_parameters(), backend.initial_modes())
        # the whole rigid body: m1 dv/dt share of (F - k q), v = p1/m1
        assert got[1] == pytest.approx(1.25 * (3 - 2 * 0.7) / total, rel=1e-12)
        assert got[0] == pytest.approx(0.4 / 1.25, rel=1e-12)
        p, modes = backend.default_parameters(), backend.initial_modes()
        np.testing.assert_allclose(backend.jacobian(0.0, x, [], p, modes),
                                   finite_differences(backend, 0.0, x, p, modes), rtol=1e-6, atol=1e-8)


# ---- the generated LU itself ---------------------------------------------------------------------


def _block_system(n: int):
    """A linear block of n unknowns whose matrix and right-hand side are parameters (the rhs reads
    the solution), to drive the written-out (n <= 3) and the banded (n > 3) LU with any numbers."""
    from test_codegen_systems import S, _der, _param, _state, _system

    a = [[S(f"a{i}{j}") for j in range(n)] for i in range(n)]
    b = [S(f"b{i}") for i in range(n)]
    z = tuple(S(f"loop.z{i}") for i in range(n))
    block = ode.LinearBlock(z, tuple(tuple(row) for row in a), tuple(b), ode.Origin("a test block"))
    params = [_param(f"a{i}{j}", 1.0 if i == j else 0.0) for i in range(n) for j in range(n)]
    params += [_param(f"b{i}", 0.0) for i in range(n)]
    return _system(f"block{n}", [_state(f"x{i}", None, f"x{i}") for i in range(n)], params, [block],
                   [_der(f"x{i}", z[i], f"der(x{i}) = z{i}") for i in range(n)], [])


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_the_generated_lu_solves_with_pivoting_and_flags_singular_matrices(n, tmp_path):
    """Against numpy.linalg.solve (LAPACK's LU): 1e-12 relative, the rounding of two different
    eliminations of well-conditioned matrices; zero diagonals need the row interchanges."""
    rng = np.random.default_rng(n)
    backends = {name: build.load_backend(_block_system(n), name, cache_dir=tmp_path) for name in ("python", "c")}
    x = np.zeros(n)
    for trial in range(6):
        a = rng.uniform(-1, 1, (n, n))
        if trial % 2 and n > 1:
            np.fill_diagonal(a, 0.0)  # only pivoting finds the nonzero entries
        b = rng.uniform(-1, 1, n)
        expected = np.linalg.solve(a, b)
        for backend in backends.values():
            p = np.concatenate([a.ravel(), b])
            np.testing.assert_allclose(backend.rhs(0.0, x, [], p, backend.initial_modes()), expected, rtol=1e-12,
                                       atol=1e-12)
    singular = np.ones((n, n)) if n > 1 else np.zeros((1, 1))
    for backend in backends.values():
        p = np.concatenate([singular.ravel(), np.ones(n)])
        with pytest.raises(np.linalg.LinAlgError, match="a test block: singular linear system at t = 0.5"):
            backend.rhs(0.5, x, [], p, backend.initial_modes())
