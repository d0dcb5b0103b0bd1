"""The benchmark harness: timing by medians, tables, the machine, and the result files.

Every benchmark section is a module with ``run(config: Config) -> Section``.  A section times bgc
and its baseline in the same run and reports ratios, so a slow or loaded machine changes the
absolute numbers but not the comparison.  ``benchmarks/run.py`` runs the sections and writes
``benchmarks/results.md`` (tables) and ``benchmarks/results.json`` (every number).
"""

from __future__ import annotations

import gc
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Config:
    """What a run measures: ``quick`` is the smoke run of the tests (tiny sizes, one repeat)."""

    quick: bool = False
    repeats: int = 5
    work: Path = ROOT / "build" / "bench"

    def sizes(self, full: Sequence[int], quick: Sequence[int] = (3, 5)) -> tuple[int, ...]:
        return tuple(quick if self.quick else full)

    def times(self) -> int:
        return 1 if self.quick else self.repeats


@dataclass
class Table:
    """One table of results: ``rows`` hold already-formatted cells, ``data`` the raw numbers."""

    title: str
    columns: list[str]
    rows: list[list[str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    data: list[dict] = field(default_factory=list)

    def add(self, cells: Sequence[str], **numbers) -> None:
        if len(cells) != len(self.columns):
            raise ValueError(f"{self.title}: {len(cells)} cells for {len(self.columns)} columns")
        self.rows.append([str(c) for c in cells])
        self.data.append(numbers)

    def markdown(self) -> str:
        lines = [f"### {self.title}", "", "| " + " | ".join(self.columns) + " |",
                 "|" + "|".join("---" for _ in self.columns) + "|"]
        lines += ["| " + " | ".join(row) + " |" for row in self.rows]
        lines += [""] + [f"- {n}" for n in self.notes] + ([""] if self.notes else [])
        return "\n".join(lines)


@dataclass
class Section:
    """A benchmark section: its tables and the headline figures the README quotes."""

    name: str
    title: str
    tables: list[Table] = field(default_factory=list)
    headlines: dict[str, str] = field(default_factory=dict)
    seconds: float = 0.0
    #: the machine of an earlier run this section's results come from (``run.py --merge``); None:
    #: the machine of the results file
    machine: dict[str, str] | None = None

    def markdown(self) -> str:
        measured = ([f"Measured in an earlier run, on {self.machine['cpu']} (load average "
                     f"{self.machine.get('load average', 'unknown')}).", ""] if self.machine else [])
        return "\n".join([f"## {self.title}", ""] + measured + [t.markdown() for t in self.tables])


def median_time(fn: Callable[[], object], repeats: int, number: int = 1, warmup: bool = False) -> float:
    """The median wall time of ``number`` calls of ``fn`` over ``repeats`` runs, per call, in seconds.

    The garbage collector is paused during each run (as ``timeit`` does) so a collection triggered
    by an earlier run is not charged to this one; ``warmup`` makes one untimed call first (caches,
    imports, lazily built tables)."""
    if warmup:
        fn()
    samples = []
    for _ in range(max(1, repeats)):
        enabled = gc.isenabled()
        gc.disable()
        try:
            start = time.perf_counter()
            for _ in range(number):
                fn()
            samples.append((time.perf_counter() - start) / number)
        finally:
            if enabled:
                gc.enable()
    return statistics.median(samples)


def calls_for(fn: Callable[[], object], budget: float = 0.2) -> int:
    """How many calls of ``fn`` fill about ``budget`` seconds (at least one)."""
    start = time.perf_counter()
    fn()
    once = max(time.perf_counter() - start, 1e-9)
    return max(1, int(budget / once))


def fit_exponent(sizes: Sequence[float], seconds: Sequence[float]) -> float:
    """The least-squares slope of log(seconds) over log(size): t ~ N^slope."""
    import numpy

    x = numpy.log(numpy.asarray(sizes, dtype=float))
    y = numpy.log(numpy.maximum(numpy.asarray(seconds, dtype=float), 1e-12))
    return float(numpy.polyfit(x, y, 1)[0])


def ratio(a: float, b: float) -> float:
    return a / b if b > 0 else float("nan")


def fmt_time(seconds: float) -> str:
    """A time with a unit that keeps three significant figures."""
    if seconds >= 1:
        return f"{seconds:.3g} s"
    if seconds >= 1e-3:
        return f"{seconds * 1e3:.3g} ms"
    if seconds >= 1e-6:
        return f"{seconds * 1e6:.3g} µs"
    return f"{seconds * 1e9:.3g} ns"


def fmt_ratio(value: float) -> str:
    return f"{value:.2f}x"


def _command(argv: Sequence[str]) -> str:
    try:
        out = subprocess.run(list(argv), capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return "not found"
    return (out.stdout or out.stderr).splitlines()[0].strip() if (out.stdout or out.stderr) else "not found"


def machine() -> dict[str, str]:
    """The machine the numbers were taken on."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        kib = int(Path("/proc/meminfo").read_text().split()[1])
        memory = f"{kib / 2**20:.1f} GiB"
    except (OSError, ValueError, IndexError):
        memory = "unknown"
    from bgc.build import find_compiler

    try:
        cc = _command([*find_compiler(), "--version"])
    except Exception:  # noqa: BLE001 -- a machine without a C compiler still describes itself
        cc = "not found"
    import numpy
    import scipy
    import sympy

    return {
        "cpu": cpu, "cores": str(os.cpu_count()), "memory": memory, "os": platform.platform(),
        "python": sys.version.split()[0], "cc": cc, "numpy": numpy.__version__, "scipy": scipy.__version__,
        "sympy": sympy.__version__, "load average": " ".join(f"{v:.2f}" for v in os.getloadavg()),
    }


README_BEGIN = "<!-- bench-headlines: generated by make bench from benchmarks/results.json -->"
README_END = "<!-- end of bench-headlines -->"


def headline_block(results: dict) -> str:
    """The README's list of headline figures from a results.json payload."""
    lines = [f"- {key}: {value}" for s in results["sections"] for key, value in s["headlines"].items()]
    info = results["machine"]
    earlier = [s for s in results["sections"] if s.get("machine")]
    now = [s["name"] for s in results["sections"] if not s.get("machine")]
    where = f"- measured on {info['cpu']}, {info['cores']} cores, Python {info['python']}"
    if earlier:
        where += f" ({', '.join(now)}); " + "; ".join(
            f"{s['name']} on {s['machine']['cpu']}, {s['machine']['cores']} cores" for s in earlier)
    lines.append(where)
    return "\n".join(lines)


def update_readme(readme: str, results: dict) -> str:
    """``readme`` with the text between the headline markers replaced by ``headline_block(results)``."""
    head, found, rest = readme.partition(README_BEGIN)
    if not found:
        raise ValueError("README.md has no bench-headlines markers")
    _, _, tail = rest.partition(README_END)
    return f"{head}{README_BEGIN}\n{headline_block(results)}\n{README_END}{tail}"


def write_results(sections: Sequence[Section], out_dir: Path, config: Config,
                  info: dict[str, str] | None = None) -> tuple[Path, Path]:
    """Write results.md and results.json under ``out_dir`` (``info``: the machine, by default this one now)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    info = info or machine()
    md = ["# bgc benchmarks", "", "Written by `make bench` (`python -m benchmarks.run`); every ratio compares "
          "two measurements of the same run. Times are medians.", "", "## Machine", ""]
    md += [f"- {k}: {v}" for k, v in info.items()]
    md += ["", "## Headlines", ""]
    md += [f"- {k}: {v}" for s in sections for k, v in s.headlines.items()]
    md += [""] + [s.markdown() for s in sections]
    md_path, json_path = out_dir / "results.md", out_dir / "results.json"
    md_path.write_text("\n".join(md).rstrip() + "\n", encoding="utf-8")
    payload = {"machine": info, "quick": config.quick, "repeats": config.times(),
               "sections": [{"name": s.name, "title": s.title, "seconds": round(s.seconds, 3),
                             "headlines": s.headlines, "tables": [asdict(t) for t in s.tables]}
                            | ({"machine": s.machine} if s.machine else {}) for s in sections]}
    json_path.write_text(json.dumps(payload, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return md_path, json_path
