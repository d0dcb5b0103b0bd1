"""`make bench`: run the benchmark sections and write benchmarks/results.md and results.json.

    python -m benchmarks.run [--quick] [--only SECTION ...] [--merge] [--out DIR] [--repeats N]

``--quick`` is the smoke run used by the tests: tiny sizes, one repeat, numbers not meaningful.
``--merge`` (with ``--only``) puts the sections just run into the existing results files in place of
their earlier results, keeps the other sections as they were, and refreshes the README headlines.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

from .harness import ROOT, Config, Section, Table, update_readme, write_results

#: section name -> module in this package; run in this order.
SECTIONS = {
    "compile": "benchmarks.compile_scaling",
    "loops": "benchmarks.loops",
    "peer": "benchmarks.peer",
    "rhs": "benchmarks.rhs_speed",
    "simulation": "benchmarks.end_to_end",
    "sweep": "benchmarks.sweep_throughput",
    "stiff": "benchmarks.stiff",
}


def run_sections(names, config: Config) -> list[Section]:
    sections = []
    for name in names:
        module = importlib.import_module(SECTIONS[name])
        start = time.perf_counter()
        print(f"bench: {name} ...", flush=True)
        section = module.run(config)
        section.seconds = time.perf_counter() - start
        print(f"bench: {name} done in {section.seconds:.1f} s", flush=True)
        for key, value in section.headlines.items():
            print(f"  {key}: {value}", flush=True)
        sections.append(section)
    return sections


def merged(fresh: list[Section], results: Path) -> list[Section]:
    """The sections of an earlier results.json with ``fresh`` in place of theirs, in SECTIONS order."""
    payload = json.loads(results.read_text(encoding="utf-8")) if results.exists() else {"sections": []}
    by_name = {s["name"]: Section(s["name"], s["title"], [Table(**t) for t in s["tables"]], dict(s["headlines"]),
                                  s["seconds"], s.get("machine") or payload["machine"]) for s in payload["sections"]}
    by_name.update({s.name: s for s in fresh})
    return [by_name[name] for name in SECTIONS if name in by_name]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.run", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes, one repeat (the tests' smoke run)")
    parser.add_argument("--only", nargs="+", choices=sorted(SECTIONS), help="run only these sections")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks", help="where results.md/json go")
    parser.add_argument("--repeats", type=int, default=5, help="runs per median (default 5)")
    parser.add_argument("--merge", action="store_true", help="with --only: keep the other sections' results")
    args = parser.parse_args(argv)
    work = ROOT / "build" / ("bench-quick" if args.quick else "bench")
    config = Config(quick=args.quick, repeats=args.repeats, work=work)
    start = time.perf_counter()
    sections = run_sections(args.only or list(SECTIONS), config)
    if args.merge and args.only and not args.quick:
        sections = merged(sections, args.out / "results.json")
    md, js = write_results(sections, args.out, config)
    if not args.quick and (not args.only or args.merge) and args.out == ROOT / "benchmarks":
        readme = ROOT / "README.md"
        results = json.loads(js.read_text(encoding="utf-8"))
        readme.write_text(update_readme(readme.read_text(encoding="utf-8"), results), encoding="utf-8")
        print(f"bench: refreshed the headlines in {readme}")
    print(f"bench: wrote {md} and {js} in {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
