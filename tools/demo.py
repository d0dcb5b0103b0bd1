"""``make demo``: compile a chapter model and simulate it, printing what a user wants to see.

Borutzky 12.2, the shunt motor: its bond graph summarised, its causal analysis, the generated code,
then the idle run-up and the load step simulated through the compiled C, compared with the
chapter's analytic steady state (eq. 12.16).
"""

from __future__ import annotations

import sys
from pathlib import Path

from bgc.analysis import substituted
from bgc.build import load_backend
from bgc.causality import assign_causality
from bgc.codegen import compile_system, write_files
from bgc.diagnostics import BgcError, render_all
from bgc.elaborate import load
from bgc.equations import derive
from bgc.simulate import simulate
from bgc.summary import summarise

MODEL = "models/shunt_motor.bg"
OUT = Path("build/demo")


def _section(title: str) -> None:
    print(f"\n== {title}")


def main() -> int:
    model = load(MODEL)
    _section("the bond graph")
    print(summarise(model).split("  parameters:")[0].rstrip())
    causal = assign_causality(model)
    _section("causality (SCAP)")
    for name, causality in causal.storage.items():
        print(f"  {model.element(name).kind.value} {name}: {causality.value} causality")
    system = derive(causal)
    _section("state equations (bond variables substituted)")
    full = substituted(system)
    for state, derivative in zip(system.states, system.derivatives, strict=True):
        print(f"  d({state.name})/dt = {derivative.rhs.xreplace(full)}")
    files = compile_system(system, "all")
    write_files(OUT, files)
    _section(f"generated code in {OUT}/")
    for name, text in sorted(files.items()):
        print(f"  {name:<16} {len(text.splitlines()):5d} lines")
    motor = load_backend(OUT, "c")
    _section("simulation through the compiled C code")
    idle = simulate(motor, 20.0, parameters={"M_load": 0.0}, rtol=1e-10, atol=1e-10)
    loaded = simulate(motor, 30.0, rtol=1e-10, atol=1e-10, points=3001)
    print(f"  {'t [s]':>6} {'omega [1/s]':>12} {'i_a [A]':>10}   (load step of -100 N m at 2.5 s)")
    for t in (0.1, 0.33, 1.0, 2.5, 3.0, 5.0, 10.0, 30.0):
        print(f"  {t:>6g} {loaded.at('omega', t):>12.4f} {loaded.at('i_a', t):>10.4f}")
    _section("idle steady state vs the chapter (eq. 12.16)")
    for name, chapter in (("omega", 172.4), ("i_a", 9.257)):
        value = idle[name][-1]
        difference = abs(value / chapter - 1)
        print(f"  {name:<6} chapter {chapter:>8g}   bgc {value:>10.4f}   relative difference {difference:.1e}")
    print("\nNext: bgc --help, README.md, docs/chapter-results.md")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BgcError as error:
        sys.stderr.write(render_all(error, getattr(error, "sources", {})))
        sys.exit(2)
