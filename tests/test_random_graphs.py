"""bgc against an acausal reference on random linear bond graphs, both backends.

``acausal.generate`` draws well-posed linear bond graphs of three families (all storages in
integral causality; dependent storages; algebraic loops) with C, I and R bonds pointing either
way, two-ports either way round, constant and sinusoidal sources.  ``acausal.reference`` writes
each as the descriptor system E w' = A w + B u over all bond efforts and flows and energy
variables, with the sign conventions stated there and no causality at all, and gives its finite
poles, its steady state and its periodic solution.  ``acausal.compare`` compiles the graph with
bgc, loads the Python and the C code, and checks bgc's states, poles, steady state, and state
derivatives and every port variable on the periodic solution and off it.

Tolerance: 1e-9 relative to the infinity norm of the reference's vector (see
``acausal.compare.TOLERANCE``): both sides are exact linear algebra in double precision on
systems accepted only with condition numbers below 1e6, so rounding stays near 1e-10, while any
wrong sign, factor or term gives an error of order one.

The graphs have 5 to SIZE_CAP = 60 elements in every family (the size the generator is meant
for; with loops torn, the largest compiles in about a second).  Graphs that bgc got wrong,
minimised by ``acausal.minimise``, live in ``tests/regressions/`` and run here too, their
reference computed now.
"""

from __future__ import annotations

import numpy
import pytest
from acausal.blas import single_threaded
from acausal.compare import check_graph
from acausal.generate import FAMILIES, MIN_ELEMENTS, generate, loop_sizes, well_posed
from acausal.graph import Bond, Element, Graph
from acausal.minimise import minimise, regressions
from acausal.reference import descriptor

#: graphs drawn per family (seeds 0 .. GRAPHS_PER_FAMILY - 1)
GRAPHS_PER_FAMILY = 100
#: the most elements (junctions and two-ports included) of a graph of each family
SIZE_CAP = {"integral": 60, "dependent": 60, "loops": 60}

CASES = [(family, seed) for family in FAMILIES for seed in range(GRAPHS_PER_FAMILY)]


@pytest.mark.parametrize(("family", "seed"), CASES, ids=[f"{f}-{s}" for f, s in CASES])
def test_random_graph(family, seed, tmp_path):
    graph = generate(family, seed, SIZE_CAP[family])
    findings = check_graph(graph, tmp_path)
    assert not findings, _report(graph, findings)


@pytest.mark.parametrize("path", regressions(), ids=[p.stem for p in regressions()])
def test_regression(path, tmp_path):
    graph = Graph.from_bg(path.read_text())
    assert well_posed(graph), f"{path.name} is no longer a well-posed graph for the reference"
    findings = check_graph(graph, tmp_path)
    assert not findings, _report(graph, findings)


def _report(graph: Graph, findings) -> str:
    lines = [f"bgc disagrees with the reference on {graph.name} ({len(graph.elements)} elements):"]
    lines += [f"  {f}" for f in findings]
    return "\n".join(lines) + "\n" + graph.to_bg()


# ---- the generator ------------------------------------------------------------------------


@pytest.mark.parametrize("family", FAMILIES)
def test_generator_is_deterministic_and_in_its_family(family):
    """Same seed, same graph; sizes within the cap; each family's defining property holds."""
    for seed in range(5):
        graph = generate(family, seed, 24)
        assert graph == generate(family, seed, 24)
        assert Graph.from_bg(graph.to_bg()) == graph
        assert MIN_ELEMENTS <= len(graph.elements) <= 24
        poles, storages = len(descriptor(graph).finite_poles()), len(graph.storages)
        sizes = loop_sizes(graph)
        if family == "integral":
            assert poles == storages and max(sizes) == 1
        elif family == "dependent":
            assert poles < storages
        else:
            assert poles == storages and max(sizes) > 1


def test_generator_varies_directions_and_sources():
    """Across the drawn graphs there are outward C/I/R bonds, reversed two-port bonds and sources,
    and sinusoidal as well as constant sources."""
    graphs = [generate(f, s, SIZE_CAP[f]) for f in FAMILIES for s in range(10)]
    bonds = [(g, b) for g in graphs for b in g.bonds]
    assert any(g.element(b.tail).kind in ("C", "I", "R") for g, b in bonds)
    assert any(b.tail_port == "1" or b.head_port == "2" for _, b in bonds)
    assert any(g.element(b.head).kind in ("Se", "Sf") for g, b in bonds)
    waveforms = {e.waveform for g in graphs for e in g.elements if e.kind in ("Se", "Sf")}
    assert waveforms == {"const", "sin", "cos"}


def test_minimiser_shrinks_to_a_well_posed_graph():
    """With a failure that every graph has, the minimiser reaches a graph that is still well posed
    and from which no element can be removed without losing that."""
    graph = generate("integral", 3, 8)
    small = minimise(graph, lambda findings: True, backends=())
    assert well_posed(small) and len(small.elements) < len(graph.elements)
    assert not any(well_posed(small.without({e.name}).tidy()) for e in small.elements)


# ---- the reference against closed forms -----------------------------------------------------


def _graph(elements, bonds, omega=1.0) -> Graph:
    return Graph("closed_form", tuple(Element(*e) for e in elements), tuple(Bond(*b) for b in bonds), omega)


@pytest.mark.parametrize("outward", [False, True])
def test_reference_rc(outward):
    """Se -> 1 -> (R, C): pole -1/(RC); steady state e_C = E, f_C = 0, q = C E.  With the C bond
    pointing out of the C, the 1-junction's effort sum makes that bond's effort -E: the C's own
    effort is its bond's, so e_C = -E and q = -C E, and its power e_C f_C is still what flows in."""
    R, C, E = 2.0, 0.3, 5.0
    c_bond = ("c", "j") if outward else ("j", "c")
    graph = _graph([("Se", "s", E), ("1", "j"), ("R", "r", R), ("C", "c", C)],
                   [("s", "j"), ("j", "r"), c_bond])
    with single_threaded():
        reference = descriptor(graph)
        reference.check_well_posed()
        numpy.testing.assert_allclose(reference.finite_poles(), [-1 / (R * C)], rtol=1e-12)
        out = dict(zip(reference.output_names, reference.outputs @ reference.steady_state(), strict=True))
    sign = -1.0 if outward else 1.0
    assert out["c_e"] == pytest.approx(sign * E, rel=1e-12) and out["c_q"] == pytest.approx(sign * C * E, rel=1e-12)
    assert abs(out["c_f"]) < 1e-12 and abs(out["r_f"]) < 1e-12 and abs(out["s_f"]) < 1e-12


def test_reference_rc_periodic_and_free_response():
    """Se = A sin(w t) on the RC: the capacitor's phasor is U/(1 + j w R C); off the periodic
    solution, q' = (u(t) - q/C)/R at any q."""
    R, C, A, w = 2.0, 0.3, 5.0, 1.7
    graph = _graph([("Se", "s", A, "sin"), ("1", "j"), ("R", "r", R), ("C", "c", C)],
                   [("s", "j"), ("j", "r"), ("j", "c")], omega=w)
    t = 0.4
    with single_threaded():
        reference = descriptor(graph)
        w_t, rate = reference.periodic(t)
        phasor = -1j * A / (1 + 1j * w * R * C)
        out = dict(zip(reference.output_names, reference.outputs @ w_t, strict=True))
        assert out["c_e"] == pytest.approx(numpy.real(phasor * numpy.exp(1j * w * t)), rel=1e-12)
        q = 0.8
        w_t, rate = reference.consistent(t, {"c.q": q})
        assert w_t[reference.index("c.q")] == pytest.approx(q, rel=1e-12)
        assert rate[reference.index("c.q")] == pytest.approx((A * numpy.sin(w * t) - q / C) / R, rel=1e-12)


def test_reference_two_masses_and_a_spring():
    """I1 -- spring -- I2, free: poles 0 and +-j sqrt(k (1/m1 + 1/m2)), k = 1/C."""
    m1, m2, C = 2.0, 3.0, 0.25
    graph = _graph([("1", "v1"), ("I", "m1", m1), ("0", "x"), ("C", "k", C), ("1", "v2"), ("I", "m2", m2)],
                   [("v1", "m1"), ("v1", "x"), ("x", "k"), ("x", "v2"), ("v2", "m2")])
    omega = numpy.sqrt((1 / C) * (1 / m1 + 1 / m2))
    with single_threaded():
        poles = descriptor(graph).finite_poles()
    numpy.testing.assert_allclose(sorted(poles, key=lambda z: z.imag), [-1j * omega, 0, 1j * omega], atol=1e-12)


@pytest.mark.parametrize("reversed_ports", [False, True])
def test_reference_tf_coupled_inertias(reversed_ports):
    """I1 and R on a 1-junction, a TF (modulus m) to I2 on another: I2 is dependent, one pole
    -(R + g)/(I1 + m^2 I2), g the Norton resistance of the source; the same with both TF bonds against
    the power flow."""
    I1, I2, R, m, g = 0.5, 2.0, 3.0, 0.7, 1.5
    ports = [("tf", "a", "1", ""), ("b", "tf", "", "2")] if reversed_ports else [("a", "tf", "", "1"),
                                                                                  ("tf", "b", "2", "")]
    graph = _graph([("Sf", "s", 1.0), ("0", "n"), ("R", "g", g), ("1", "a"), ("I", "i1", I1), ("R", "r", R),
                    ("TF", "tf", m), ("1", "b"), ("I", "i2", I2)],
                   [("s", "n"), ("n", "g"), ("n", "a"), ("a", "i1"), ("a", "r"), *ports, ("b", "i2")])
    with single_threaded():
        reference = descriptor(graph)
        reference.check_well_posed()
        poles = reference.finite_poles()
        out = dict(zip(reference.output_names, reference.outputs @ reference.steady_state(), strict=True))
    numpy.testing.assert_allclose(poles, [-(R + g) / (I1 + m * m * I2)], rtol=1e-12)
    # the TF's own port variables obey its law whatever the bond directions
    assert out["tf_e1"] == pytest.approx(m * out["tf_e2"], rel=1e-12, abs=1e-15)
    assert out["tf_f2"] == pytest.approx(m * out["tf_f1"], rel=1e-12)
    # port 2's flow leaves the TF; with its bond pointing into the TF, the 1-junction b's effort sum
    # flips the signs of the I's effort and flow against the port's (their product, the power, is kept)
    sign = -1.0 if reversed_ports else 1.0
    assert out["i2_f"] == pytest.approx(sign * out["tf_f2"], rel=1e-12)


def test_reference_tf_oscillator():
    """I -- TF(m) -- C: an undamped oscillator at m / sqrt(I C)."""
    I, C, m = 0.5, 0.2, 3.0
    graph = _graph([("1", "a"), ("I", "i", I), ("TF", "tf", m), ("0", "b"), ("C", "c", C)],
                   [("a", "i"), ("a", "tf", "", "1"), ("tf", "b", "2", ""), ("b", "c")])
    with single_threaded():
        poles = descriptor(graph).finite_poles()
    numpy.testing.assert_allclose(sorted(poles, key=lambda z: z.imag), [-1j * m / numpy.sqrt(I * C),
                                                                         1j * m / numpy.sqrt(I * C)], atol=1e-12)


def test_reference_rejects_ill_posed_graphs():
    """Two effort sources on one 0-junction (a singular pencil) and an undamped C charged by a
    flow source (no steady state) are not graphs the reference serves for."""
    two_sources = _graph([("Se", "a", 1.0), ("Se", "b", 2.0), ("0", "j"), ("R", "r", 1.0)],
                         [("a", "j"), ("b", "j"), ("j", "r")])
    integrator = _graph([("Sf", "s", 1.0), ("0", "j"), ("C", "c", 1.0)], [("s", "j"), ("j", "c")])
    assert not well_posed(two_sources) and not well_posed(integrator)
