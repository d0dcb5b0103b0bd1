"""``bgc draw``: the drawn bond graph, read back from the SVG that Graphviz's dot lays out.

The structure is checked on real output, not on the DOT text alone: every element is a node and
every bond an edge; on each edge the half arrow (a seven-point polygon in dot's SVG) sits at the
bond's head and the causal stroke (a ``tee``, a five-point polygon) at the end that receives the
effort, found by which end of the drawn line each shape lies at.  The strokes of the shunt motor
(Fig. 12.7) and the clutch (Fig. 12.32) are compared with tables worked out by hand from the
chapter's causal bond graphs; those of every model with bgc's causality assignment.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import pytest

import bgc
from bgc import draw, ode
from bgc.causality import Causality, assign_causality
from bgc.cli import main
from bgc.diagnostics import BgcError
from bgc.pipeline import compile_file
from tools.figures import BOND_GRAPHS, bond_graph_path

ROOT = Path(__file__).resolve().parents[1]
MODELS = sorted(p.stem for p in (ROOT / "models").glob("*.bg"))
SVG = "{http://www.w3.org/2000/svg}"
CONFLICT_MODEL = ROOT / "tests" / "models" / "buck_both_switches_on.bg"


# ---- reading dot's SVG ----------------------------------------------------------------------


@dataclass(frozen=True)
class Edge:
    start: str  # the edge as dot drew it: from start to end
    end: str
    classes: frozenset[str]
    lines: int  # drawn paths: 2 for a multibond's double line
    dashed: bool
    shapes: tuple[tuple[str, str], ...]  # ('vee' or 'tee', 'start' or 'end'), one per arrow shape
    label: str
    colour: str


@dataclass(frozen=True)
class Picture:
    nodes: dict[str, frozenset[str]]  # node id ('element:j_shaft') -> its classes
    node_text: dict[str, tuple[float, float, str]]  # node id -> position and text of its first line
    node_fill: dict[str, str]
    edges: dict[str, Edge]  # edge id ('bond:b3', 'signal:field:motor')
    clusters: dict[str, tuple[tuple[float, float, float, float], str]]  # id -> bounding box, label
    texts: tuple[str, ...]  # every text of the drawing


def _classes(group: ET.Element) -> frozenset[str]:
    return frozenset(group.get("class", "").split())


def _points(text: str) -> list[tuple[float, float]]:
    numbers = [float(n) for n in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", text)]
    return list(zip(numbers[::2], numbers[1::2], strict=True))


def _edge(group: ET.Element) -> Edge:
    start, _, end = (re.sub(r":(n|ne|e|se|s|sw|w|nw|c)$", "", end)  # the node, not its compass port
                     for end in group.find(f"{SVG}title").text.partition("->"))
    paths = [p for p in group.iter(f"{SVG}path") if p.get("stroke") not in ("transparent", None)]
    line = _points(paths[0].get("d"))
    shapes = []
    for polygon in group.iter(f"{SVG}polygon"):
        points = _points(polygon.get("points"))
        cx, cy = sum(x for x, _ in points) / len(points), sum(y for _, y in points) / len(points)
        near_start = math.dist((cx, cy), line[0]) < math.dist((cx, cy), line[-1])
        shapes.append(("tee" if len(points) == 5 else "vee", "start" if near_start else "end"))
    label = " ".join(t.text for t in group.iter(f"{SVG}text"))
    return Edge(start, end, _classes(group), len(paths), any(p.get("stroke-dasharray") for p in paths),
                tuple(sorted(shapes)), label, paths[0].get("stroke"))


def parse(svg: bytes | str) -> Picture:
    root = ET.fromstring(svg)
    nodes, node_text, node_fill, edges, clusters = {}, {}, {}, {}, {}
    for group in root.iter(f"{SVG}g"):
        classes, ident = _classes(group), group.get("id", "")
        if "node" in classes:
            nodes[ident] = classes
            first = group.find(f".//{SVG}text")
            node_text[ident] = (float(first.get("x")), float(first.get("y")), first.text)
            shapes = [*group.iter(f"{SVG}path"), *group.iter(f"{SVG}polygon")]
            node_fill[ident] = shapes[0].get("fill") if shapes else "none"
        elif "edge" in classes:
            edges[ident] = _edge(group)
        elif "cluster" in classes and group.find(f"{SVG}path") is not None:  # an unframed one draws nothing
            xs, ys = zip(*_points(group.find(f"{SVG}path").get("d")), strict=True)
            clusters[ident] = ((min(xs), min(ys), max(xs), max(ys)), group.find(f"{SVG}text").text)
    texts = tuple(t.text or "" for t in root.iter(f"{SVG}text"))
    return Picture(nodes, node_text, node_fill, edges, clusters, texts)


def picture(model: str | Path, **options) -> Picture:
    path = model if isinstance(model, Path) else ROOT / "models" / f"{model}.bg"
    return parse(draw.render(draw.draw(bgc.load(str(path)), **options), "svg"))


def bond_ends(bond, edge: Edge) -> dict[str, str]:
    """'vee' and 'tee' -> the end of the bond ('head' or 'tail') where dot drew that shape."""
    assert {edge.start, edge.end} == {bond.tail, bond.head}
    node_at = {"start": edge.start, "end": edge.end}
    ends = {}
    for shape, where in edge.shapes:
        assert shape not in ends, f"{bond.name}: two {shape} shapes"
        ends[shape] = "head" if node_at[where] == bond.head else "tail"
    return ends


# ---- every model: nodes, bonds, half arrows and strokes -------------------------------------


@pytest.mark.parametrize("causal", [True, False], ids=["causal", "acausal"])
@pytest.mark.parametrize("name", MODELS)
def test_every_element_is_a_node_and_every_bond_an_edge_with_its_half_arrow_and_stroke(name, causal):
    model = bgc.load(str(ROOT / "models" / f"{name}.bg"))
    drawn = parse(draw.render(draw.draw(model, causal=causal), "svg"))
    elements = {i.split(":", 1)[1] for i, c in drawn.nodes.items() if "element" in c}
    assert elements == {e.name for e in model.elements}
    bonds = {i.split(":", 1)[1]: e for i, e in drawn.edges.items() if "bond" in e.classes}
    assert set(bonds) == {b.name for b in model.bonds}
    strokes = assign_causality(model).strokes if causal else {}
    for bond in model.bonds:
        edge = bonds[bond.name]
        ends = bond_ends(bond, edge)
        assert ends["vee"] == "head", f"{bond.name}: the half arrow is not at the head {bond.head}"
        if causal:
            assert ends["tee"] == strokes[bond.name].value, f"{bond.name}: stroke at the wrong end"
        else:
            assert "tee" not in ends
        assert edge.lines == (2 if bond.dimension > 1 else 1)
        assert not edge.dashed


#: Fig. 12.7, worked out by hand: the end of each bond that receives the effort.  The armature
#: inductance and the flywheel in integral causality set the flows of the two 1-junctions; the
#: source sets the 0-junction's effort; the gyrator passes flow to flow.
SHUNT_MOTOR = {"b1": "j_supply", "b2": "field", "b3": "j_armature", "b4": "j_armature", "b5": "armature_L",
               "b6": "j_armature", "b7": "j_shaft", "b8": "flywheel", "b9": "j_shaft", "b10": "j_shaft"}
#: Fig. 12.32: invariant structure and invariant causality, the same in both modes (b = 1 slipping,
#: b = 0 sticking): both inertias integral, the clutch's 0-junction takes its moment from the slip
#: junction, whose flow comes from it; the switched sinks impose efforts through their MTFs.
CLUTCH = {"b1": "j_w1", "b2": "J1_disk", "b3": "j_w1", "b4": "j_w2", "b5": "j_clutch", "b6": "j_slip",
          "b7": "sw_slip", "b8": "j_slip", "b9": "sw_stick", "b10": "J2_disk", "b11": "j_w2"}


@pytest.mark.parametrize("name, expected", [("shunt_motor", SHUNT_MOTOR), ("clutch", CLUTCH)])
def test_strokes_sit_where_the_chapter_puts_them(name, expected):
    model = bgc.load(str(ROOT / "models" / f"{name}.bg"))
    drawn = parse(draw.render(draw.draw(model), "svg"))
    found = {}
    for bond in model.bonds:
        tee = bond_ends(bond, drawn.edges[f"bond:{bond.name}"])["tee"]
        found[bond.name] = bond.head if tee == "head" else bond.tail
    assert found == expected


# ---- highlights -----------------------------------------------------------------------------


@pytest.mark.parametrize("name, derivative", [
    ("inverted_pendulum", {"cart", "rod_J", "rod_x", "rod_y"}),
    ("unbalanced_rotor", {"m2_x", "m2_y"}),
    ("manipulator", {"body1_y", "body2"}),
    ("piezo_seismometer", {"crystal_C"}),
    ("shunt_motor", set()),
])
def test_storage_elements_in_derivative_causality_are_highlighted(name, derivative):
    drawn = picture(name)
    marked = {i.split(":", 1)[1] for i, c in drawn.nodes.items() if "derivative" in c}
    assert marked == derivative
    fill = draw.dot.COLOURS["derivative"][1]
    assert {i.split(":", 1)[1] for i, f in drawn.node_fill.items() if f == fill} == derivative
    legend = [t for t in drawn.texts if t.startswith("\u25a0 derivative causality")]
    model = bgc.load(str(ROOT / "models" / f"{name}.bg"))
    order = [e.name for e in model.elements if e.name in derivative]
    assert legend == ([f"\u25a0 derivative causality: {', '.join(order)}"] if derivative else [])


def test_the_seismometer_amplifier_loop_is_highlighted_with_its_modulation():
    """u_p = u_C + u_a at the 1-junction, u_a = -A u_p by the op-amp: a zero-order causal path."""
    drawn = picture("piezo_seismometer")
    loop = {i.split(":", 1)[1] for i, e in drawn.edges.items() if "bond" in e.classes and "loop" in e.classes}
    assert loop == {"b10", "b11", "b15"}
    assert "loop" in drawn.edges["signal:up_sensor:opamp"].classes
    assert all(e.colour == draw.dot.COLOURS["loop"][0] for i, e in drawn.edges.items() if "loop" in e.classes)
    assert "\u2501\u2501 algebraic loop (zero-order causal path): b10, b11, b15" in drawn.texts


def _equation_loops(system: ode.OdeSystem) -> list[set[str]]:
    """The tearing variables of each algebraic loop the equation stage solves (``algebraic loop k``)."""
    loops: dict[str, set[str]] = {}
    for step in system.steps:
        found = re.match(r"algebraic loop \d+", step.origin.text)
        if found and isinstance(step, (ode.NewtonBlock, ode.LinearBlock)):
            # (the Jacobian's blocks of the same loop solve for d(z)/d(x): not bond variables)
            loops.setdefault(found.group(), set()).update(str(t) for t in step.targets if not str(t).startswith("d("))
        elif found and "tearing variable" in step.origin.text:
            loops.setdefault(found.group(), set()).add(str(step.target))
    return list(loops.values())


RESISTOR_LOOP = """model loop
  Se u = 10
  1 j1; 0 j2; 1 j3
  R r1 = 1
  R r2{law}
  R r3 = 3
  C c = 1
  bond u -> j1
  bond j1 -> r1
  bond j1 -> j2
  bond j2 -> r2
  bond j2 -> j3
  bond j3 -> r3
  bond j3 -> c
end
"""
#: Models whose equations derive quickly (the three with derivative causality of inertias need
#: index reduction, which takes tens of seconds and is not what is compared here).
QUICK = [m for m in MODELS if m not in ("inverted_pendulum", "manipulator", "unbalanced_rotor")]


@pytest.mark.parametrize("case", [*QUICK, "linear_resistor_loop", "nonlinear_resistor_loop"])
def test_loops_found_in_the_drawing_are_those_the_equations_solve(case, tmp_path):
    """Two independent routes to the same loops: causal paths on bond variables, and the loops
    the equation stage tears (each torn loop's tearing variables lie in one loop of the drawing)."""
    if case.endswith("resistor_loop"):
        path = tmp_path / "loop.bg"
        path.write_text(RESISTOR_LOOP.format(law=": f = e^3" if case.startswith("nonlinear") else " = 2"))
    else:
        path = ROOT / "models" / f"{case}.bg"
    causal = assign_causality(bgc.load(str(path)))
    drawn = [set(loop.variables) for loop in draw.algebraic_loops(causal)]
    torn = _equation_loops(compile_file(str(path)))
    # one to one: each loop of the drawing holds the tearing variables of exactly one torn loop
    assert len(drawn) == len(torn)
    for variables in drawn:
        assert [tearing <= variables for tearing in torn].count(True) == 1, (variables, torn)
    if case.endswith("resistor_loop"):
        assert drawn  # the cases that have a loop do show it


def test_a_causal_conflict_still_draws_with_the_conflict_marked_and_exits_2(tmp_path, monkeypatch, capsys):
    """Fig. 12.46: with both switches on, the supply and the closed diode both drive the node."""
    monkeypatch.chdir(ROOT)
    out = tmp_path / "conflict.svg"
    assert main(["draw", str(CONFLICT_MODEL.relative_to(ROOT)), "-o", str(out)]) == 2
    result = capsys.readouterr()
    assert result.out == f"wrote {out} (the causal conflict marked)\n"
    assert result.err.splitlines()[0] == (
        "tests/models/buck_both_switches_on.bg:13:3: error: causal conflict at 0-junction 'node': effort source "
        "'supply' and effort source 'diode_closed' both impose effort")
    assert result.err.endswith("1 error generated.\n") and "Traceback" not in result.err
    drawn = parse(out.read_bytes())
    marked = {i.split(":", 1)[1] for i, c in drawn.nodes.items() if "conflict" in c}
    assert marked == {"node", "supply", "diode_closed"}
    assert {i for i, e in drawn.edges.items() if "conflict" in e.classes} == {"bond:b1", "bond:b2"}
    assert not any(s == "tee" for e in drawn.edges.values() for s, _ in e.shapes)  # drawn without strokes
    assert any("causal conflict at 0-junction 'node'" in t for t in drawn.texts)
    assert any(t.endswith("(bond graph with a causal conflict)") for t in drawn.texts)


# ---- multibonds, clusters, signals ----------------------------------------------------------


def test_multibonds_are_double_lines_with_their_dimension():
    model = bgc.load(str(ROOT / "models" / "manipulator.bg"))
    drawn = picture("manipulator")
    for bond in model.bonds:
        edge = drawn.edges[f"bond:{bond.name}"]
        assert edge.lines == (2 if bond.dimension == 3 else 1)
        assert edge.label == (f"{bond.name} [3]" if bond.dimension == 3 else bond.name)
    assert sum(b.dimension == 3 for b in model.bonds) == 9
    assert drawn.node_text["element:body2"][2] == "I[3] : body2"


def _inside(point: tuple[float, float], box: tuple[float, float, float, float]) -> bool:
    return box[0] <= point[0] <= box[2] and box[1] <= point[1] <= box[3]


def test_submodels_are_labelled_clusters_holding_their_elements():
    model = bgc.load(str(ROOT / "models" / "heat_exchanger.bg"))
    drawn = picture("heat_exchanger")
    assert {i: label for i, (_, label) in drawn.clusters.items()} == {
        "cluster:water": "water (tube)", "cluster:oil": "oil (tube)"}
    for element in model.elements:
        x, y, text = drawn.node_text[f"element:{element.name}"]
        prefix = element.name.partition(".")[0] if "." in element.name else None
        for cluster, (box, _) in drawn.clusters.items():
            assert _inside((x, y), box) == (cluster == f"cluster:{prefix}"), element.name
        if element.kind.is_junction:
            assert text in ("0", "1")
        else:
            assert text.endswith(" : " + element.name.rpartition(".")[2])  # the name local to its cluster


def test_flat_drawing_has_no_clusters_and_full_names():
    drawn = picture("heat_exchanger", flat=True)
    assert drawn.clusters == {}
    assert drawn.node_text["element:water.store"][2] == "C : water.store"


def signal_ends(edge: Edge) -> tuple[str, str]:
    """A signal's source and target, read from the end where dot drew its one arrowhead (a
    feedback is laid out from its target back to its source)."""
    assert [shape for shape, _ in edge.shapes] == ["vee"], edge
    return (edge.start, edge.end) if edge.shapes[0][1] == "end" else (edge.end, edge.start)


def edge_paths(svg: bytes) -> dict[str, list[tuple[float, float]]]:
    """Edge id -> the points of its (first) drawn line, in SVG coordinates (y grows downwards)."""
    paths = {}
    for group in ET.fromstring(svg).iter(f"{SVG}g"):
        if "edge" in _classes(group):
            paths[group.get("id")] = _points(next(group.iter(f"{SVG}path")).get("d"))
    return paths


@pytest.mark.parametrize("name", MODELS)
def test_hanging_one_ports_sit_right_above_or_below_their_junction(name):
    """Each junction's hanging one-ports (the ``rank=same`` groups of the DOT text) are drawn next
    to it: their bonds are straight vertical lines of one short length, with nothing in between."""
    drawing = draw.draw(bgc.load(str(ROOT / "models" / f"{name}.bg")))
    paths = edge_paths(draw.render(drawing, "svg"))
    stars = [re.findall(r'"([^"]+)"', group) for group in re.findall(r"\{rank=same; ([^}]*)\}", drawing.dot())]
    hanging = [b for b in drawing.scene.bonds
               for anchor, *leaves in stars if {b.bond.tail, b.bond.head} in ({anchor, leaf} for leaf in leaves)]
    assert len(hanging) == sum(len(star) - 1 for star in stars) > 0
    for line in hanging:
        points = paths[f"bond:{line.bond.name}"]
        assert max(abs(x - points[0][0]) for x, _ in points) < 1, f"{line.bond.name} is not vertical"
        assert abs(points[-1][1] - points[0][1]) < 40, f"{line.bond.name} is long: something lies in between"


@pytest.mark.parametrize("name, feedback", [("electronic_balance", "signal:amp_limit:amplifier"),
                                            ("three_tank", "signal:pump_lag:pump")])
def test_a_feedback_signal_runs_under_the_graph_with_its_arrow_at_its_target(name, feedback):
    path = ROOT / "models" / f"{name}.bg"
    svg = draw.render(draw.draw(bgc.load(str(path))), "svg")
    drawn, line = parse(svg), edge_paths(svg)[feedback]
    edge = drawn.edges[feedback]
    assert signal_ends(edge) == tuple(feedback.split(":")[1:])  # laid out backwards, the arrow at its target
    assert (edge.start, edge.end) == tuple(feedback.split(":")[:0:-1])
    lowest_node = max(y for node, (_, y, _) in drawn.node_text.items() if node.startswith("element:"))
    assert max(y for _, y in line) > lowest_node  # below every element of the bond graph


def test_signal_connections_are_dashed_arrows_between_the_right_nodes():
    motor = picture("shunt_motor")
    assert [i for i, e in motor.edges.items() if "signal" in e.classes] == ["signal:field:motor"]
    assert motor.edges["signal:field:motor"].dashed
    exchanger = picture("heat_exchanger")
    signals = {signal_ends(e) for e in exchanger.edges.values() if "signal" in e.classes}
    # the PID chain of Fig. 12.81: oil temperature -> PID -> saturation -> lag -> water valve
    assert {("oil.store", "controller"), ("controller", "valve_limit"), ("valve_limit", "valve_lag"),
            ("valve_lag", "water_valve")} <= signals
    # the log-mean temperature difference reads both tubes' temperatures (eq. 12.90a)
    assert {("oil.store", "conduction"), ("water.store", "conduction")} <= signals
    blocks = {i: exchanger.node_text[i][2] for i, c in exchanger.nodes.items() if "block" in c}
    assert blocks == {"block:controller": "controller", "block:valve_limit": "valve_limit",
                      "block:valve_lag": "valve_lag"}
    pendulum = picture("inverted_pendulum")
    assert {signal_ends(e) for e in pendulum.edges.values() if "signal" in e.classes} == {
        ("j_phi", "phi"), ("phi", "tx"), ("phi", "ty")}  # der(phi) = j_phi.f modulates both MTFs
    assert all(e.dashed for e in pendulum.edges.values() if "signal" in e.classes)


# ---- output, errors, determinism ------------------------------------------------------------


@pytest.mark.parametrize("suffix, magic", [("svg", b"<?xml"), ("png", b"\x89PNG"), ("pdf", b"%PDF"),
                                           ("dot", b'digraph "shunt_motor" {')])
def test_bgc_draw_writes_each_format(suffix, magic, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    out = tmp_path / f"motor.{suffix}"
    assert main(["draw", "models/shunt_motor.bg", "-o", str(out)]) == 0
    assert capsys.readouterr() == (f"wrote {out}\n", "")
    assert out.read_bytes().startswith(magic)


def test_missing_dot_is_a_one_line_error_naming_the_fix_and_dot_output_still_works(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    monkeypatch.setenv("PATH", str(tmp_path))  # no dot program on it
    assert main(["draw", "models/clutch.bg", "-o", str(tmp_path / "c.svg")]) == 2
    assert capsys.readouterr() == ("", "bgc: error: drawing to .svg needs Graphviz's dot program, not found on "
                                   "PATH: install Graphviz (apt-get install graphviz, brew install graphviz) or "
                                   "draw to .dot\n1 error generated.\n")
    assert not (tmp_path / "c.svg").exists()
    assert main(["draw", "models/clutch.bg", "-o", str(tmp_path / "c.dot")]) == 0
    assert (tmp_path / "c.dot").read_text() == draw.bond_graph_dot(bgc.load(str(ROOT / "models" / "clutch.bg")))


def test_missing_graphviz_package_is_an_error_naming_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "graphviz", None)  # 'import graphviz' now raises ImportError
    drawing = draw.draw(bgc.load(str(ROOT / "models" / "clutch.bg")))
    with pytest.raises(BgcError) as error:
        draw.render(drawing, "png")
    assert [d.message for d in error.value.diagnostics] == [
        "drawing to .png needs the Python package graphviz: pip install 'bgc[draw]' (or draw to .dot, "
        "which needs nothing)"]
    assert draw.render(drawing, "dot").startswith(b'digraph "clutch"')


def test_an_unknown_suffix_is_an_error(capsys):
    assert main(["draw", str(ROOT / "models" / "clutch.bg"), "-o", "clutch.jpg"]) == 2
    assert capsys.readouterr() == ("", "bgc: error: cannot draw to 'clutch.jpg': the file name must end in .svg, "
                                   ".png, .pdf, .dot\n1 error generated.\n")


def test_without_output_the_dot_text_goes_to_standard_output(capsys):
    path = str(ROOT / "models" / "heated_tank.bg")
    assert main(["draw", path, "--acausal"]) == 0
    out = capsys.readouterr().out
    assert out == draw.bond_graph_dot(bgc.load(path), causal=False)
    assert "tee" not in out


def test_dot_text_is_the_same_under_any_hash_seed():
    script = ("import bgc, sys; from bgc import draw; "
              "sys.stdout.write(''.join(draw.bond_graph_dot(bgc.load(f'models/{m}.bg')) "
              "for m in ('heat_exchanger', 'two_tank_fdi', 'piezo_seismometer', 'manipulator')))")
    # two interpreters with different hash seeds; sets of names iterated anywhere would differ
    runs = {subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, check=True,
                           env={**os.environ, "PYTHONHASHSEED": seed}).stdout for seed in ("0", "4242")}
    assert len(runs) == 1


def test_a_loaded_model_shows_its_causal_bond_graph_in_a_notebook(monkeypatch, tmp_path):
    model = bgc.load(str(ROOT / "models" / "inverted_pendulum.bg"))
    drawn = parse(model._repr_svg_())
    assert {i.split(":", 1)[1] for i, c in drawn.nodes.items() if "derivative" in c} == {
        "cart", "rod_J", "rod_x", "rod_y"}
    monkeypatch.setenv("PATH", str(tmp_path))  # without Graphviz the notebook falls back to the text repr
    assert model._repr_svg_() is None


# ---- the chapter's figures ------------------------------------------------------------------


def test_every_chapter_model_has_its_committed_drawing_linked_from_the_readme():
    assert sorted(BOND_GRAPHS) == MODELS
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for name in MODELS:
        path = bond_graph_path(name)
        assert f"[{name}]({path.as_posix()})" in readme
        model = bgc.load(str(ROOT / "models" / f"{name}.bg"))
        drawn = parse((ROOT / path).read_bytes())  # up to date with the model, as 'make figures' draws it
        elements = {i.split(":", 1)[1] for i, c in drawn.nodes.items() if "element" in c}
        assert elements == {e.name for e in model.elements}
        causal = assign_causality(model)
        for bond in model.bonds:
            ends = bond_ends(bond, drawn.edges[f"bond:{bond.name}"])
            assert ends == {"vee": "head", "tee": causal.strokes[bond.name].value}
        derivative = {n for n, c in causal.storage.items() if c is Causality.DERIVATIVE}
        assert {i.split(":", 1)[1] for i, c in drawn.nodes.items() if "derivative" in c} == derivative
