"""``make figures``: the chapter's time-response figures redrawn from bgc's compiled models, and
the causal bond graph of every chapter model.

Each entry of ``FIGURES`` names the chapter figure, the model, its parameter overrides, the
simulated time and the variables drawn; the runs go through the compiled C code (needs the
'plot' extra).  Each model of ``BOND_GRAPHS`` is drawn by ``bgc.draw`` as its causal bond graph
into ``fig12_NN_<model>_bond_graph.svg``, NN the chapter's figure of that bond graph (needs the
'draw' extra and Graphviz's dot program); ``--bond-graphs`` draws only those.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

from bgc.build import load_backend
from bgc.pipeline import compile_file
from bgc.plot import plot_run
from bgc.simulate import simulate

__all__ = ["FIGURES", "BOND_GRAPHS", "bond_graph_path", "main"]


@dataclass(frozen=True)
class Figure:
    name: str  # file name in docs/figures, after the chapter's figure number
    model: str
    t_end: float
    variables: tuple[str, ...]
    parameters: dict[str, float] = field(default_factory=dict)
    method: str = "LSODA"
    points: int = 2001


FIGURES = (
    Figure("fig12_08_shunt_motor", "shunt_motor", 6.0, ("omega", "i_a")),
    Figure("fig12_13_rotor_speed", "unbalanced_rotor", 300.0, ("omega", "y1_dev"), points=6001),
    Figure("fig12_22_balance", "electronic_balance", 1.0, ("y",)),
    Figure("fig12_33_clutch", "clutch", 10.0, ("omega1", "omega2")),
    Figure("fig12_40_quarter_vehicle", "quarter_vehicle", 3.0, ("mode_b", "v_rel", "x1_wheel", "x2_chassis"),
           method="RK45", points=6001),
    Figure("fig12_53_buck_converter", "buck_converter", 0.05, ("i_L", "u_C"), method="RK45", points=20001),
    Figure("fig12_55_buck_ripple", "buck_converter", 0.1, ("i_L",), method="RK45", points=20001),
    Figure("fig12_59_manipulator", "manipulator", 300.0, ("omega1", "omega2", "Theta2")),
    Figure("fig12_62_three_tank", "three_tank", 2000.0, ("h1", "h2", "h3")),
    Figure("fig12_64_three_tank_pid", "three_tank", 1000.0, ("h3", "Q_s"), {"scenario": 1}),
    Figure("fig12_72_fdi_leakage", "two_tank_fdi", 100.0, ("p1", "tp1", "f1", "f2"), {"scenario": 1}),
    Figure("fig12_77_heated_tank", "heated_tank", 6000.0, ("h", "T")),
    Figure("fig12_81_heat_exchanger", "heat_exchanger", 12000.0, ("T_oil", "mdot_w"), {"controlled": 1}),
)


#: The chapter's models in the order of its sections, each with the figure of its bond graph.
BOND_GRAPHS = {"inverted_pendulum": "12_03", "shunt_motor": "12_07", "unbalanced_rotor": "12_12",
               "electronic_balance": "12_21", "piezo_seismometer": "12_27", "clutch": "12_32",
               "quarter_vehicle": "12_35", "buck_converter": "12_52", "manipulator": "12_58", "three_tank": "12_61",
               "two_tank_fdi": "12_68", "heated_tank": "12_76", "heat_exchanger": "12_79"}


def bond_graph_path(model: str, out: Path = Path("docs/figures")) -> Path:
    """Where ``make figures`` draws the causal bond graph of a chapter model."""
    return out / f"fig{BOND_GRAPHS[model]}_{model}_bond_graph.svg"


def draw_bond_graph(model: str, out: Path) -> Path:
    from bgc import draw as drawing
    from bgc.elaborate import load

    path = bond_graph_path(model, out)
    path.write_bytes(drawing.render(drawing.draw(load(f"models/{model}.bg")), "svg"))
    return path


def draw(figure: Figure, out: Path) -> Path:
    system = compile_file(f"models/{figure.model}.bg")
    run = simulate(load_backend(system, "c"), figure.t_end, parameters=figure.parameters,
                   method=figure.method, points=figure.points)
    units = {o.target.name: o.unit for o in system.outputs if o.unit}
    path = out / f"{figure.name}.png"
    plot_run(run, str(path), list(figure.variables), units=units)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.figures", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/figures", help="output directory (default docs/figures)")
    parser.add_argument("--bond-graphs", action="store_true", help="only the bond graphs (no simulation)")
    parser.add_argument("names", nargs="*", help="only these figures or models (default: all)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for model in BOND_GRAPHS:  # in the chapter's order
        if not args.names or model in args.names:
            print(f"wrote {draw_bond_graph(model, out).as_posix()}")
    for figure in () if args.bond_graphs else FIGURES:
        if not args.names or figure.name in args.names:
            print(f"wrote {draw(figure, out).as_posix()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
