"""Against a peer: BondGraphTools and bgc derive the equations of the same chain, side by side.

BondGraphTools (PyPI ``BondGraphTools``) is the established Python bond-graph package; its
``constitutive_relations`` turns a bond graph into implicit equations, the work of bgc's parse,
causality and equation stages.  It runs in its own virtual environment (``build/peer-venv``,
created here from ``benchmarks/peer-requirements.txt``) so neither tool's dependencies touch the
other's.  Both tools' linear systems must have the same eigenvalues before a time counts.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import venv
from pathlib import Path

import numpy

from .families import chain
from .harness import ROOT, Config, Section, Table, fmt_ratio, fmt_time, median_time, ratio

PEER_VENV = ROOT / "build" / "peer-venv"
REQUIREMENTS = Path(__file__).with_name("peer-requirements.txt")
SCRIPT = Path(__file__).with_name("peer_bgt.py")
#: the peer is roughly quadratic (about 30 s at N = 20), so larger chains are not run for it.
SIZES = (5, 10, 20)
EIGENVALUE_TOLERANCE = 1e-8  # relative; both sides solve the same linear system in double precision


def peer_python(venv_dir: Path = PEER_VENV) -> Path:
    """The peer environment's interpreter, created and installed on first use."""
    python = venv_dir / "bin" / "python"
    stamp = venv_dir / ".installed"
    if python.exists() and stamp.exists() and stamp.read_text() == REQUIREMENTS.read_text():
        return python
    print(f"bench: installing BondGraphTools into {venv_dir} ...", flush=True)
    venv.EnvBuilder(with_pip=True, clear=True).create(venv_dir)
    install = subprocess.run([str(python), "-m", "pip", "install", "-q", "--disable-pip-version-check",
                              "-r", str(REQUIREMENTS)], capture_output=True, text=True)
    if install.returncode != 0:
        raise RuntimeError(f"installing the peer failed:\n{install.stdout}{install.stderr}")
    stamp.write_text(REQUIREMENTS.read_text())
    return python


def run_peer(python: Path, n: int, repeats: int) -> dict:
    out = subprocess.run([str(python), str(SCRIPT), str(n), str(repeats)], capture_output=True, text=True,
                         check=True, timeout=3600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def bgc_stages(n: int, work: Path):
    """Closures timing bgc on the chain: the equation stage alone, and text to equations."""
    from bgc.causality import assign_causality
    from bgc.elaborate import load
    from bgc.equations import derive

    path = work / f"chain_{n}.bg"
    path.write_text(chain(n), encoding="utf-8")
    causal = assign_causality(load(str(path)))
    return (lambda: derive(causal)), (lambda: derive(assign_causality(load(str(path))))), causal


def bgc_eigenvalues(causal) -> list[list[float]]:
    from bgc.analysis import linearize
    from bgc.equations import derive

    a = linearize(derive(causal), [], [], at={}).A
    values = sorted(numpy.linalg.eigvals(a), key=lambda z: (round(z.real, 9), round(z.imag, 9)))
    return [[float(z.real), float(z.imag)] for z in values]


def same_spectrum(a: list[list[float]], b: list[list[float]], tolerance: float = EIGENVALUE_TOLERANCE) -> bool:
    """True when two sorted eigenvalue lists agree to ``tolerance`` relative to the largest modulus."""
    if len(a) != len(b):
        return False
    za, zb = (numpy.array([complex(*z) for z in v]) for v in (a, b))
    scale = max(1.0, float(numpy.abs(za).max(initial=0.0)))
    return bool(numpy.all(numpy.abs(za - zb) <= tolerance * scale))


def run(config: Config) -> Section:
    section = Section("peer", "Against a peer: BondGraphTools constitutive_relations vs bgc's equation stage")
    table = Table("Mass-spring-damper chain: deriving the equations",
                  ["N", "states", "BondGraphTools", "bgc equations", "bgc text to equations", "peer / bgc equations",
                   "peer / bgc text to equations", "same eigenvalues"])
    work = config.work / "peer"
    work.mkdir(parents=True, exist_ok=True)
    python = peer_python()
    repeats = min(3, config.times())
    sizes = config.sizes(SIZES, quick=(3,))
    for n in sizes:
        peer = run_peer(python, n, 1 if n >= 20 else repeats)
        peer_time = float(numpy.median(peer["seconds"]))
        equations, text_to_equations, causal = bgc_stages(n, work)
        ours = median_time(equations, config.times(), warmup=True)
        ours_all = median_time(text_to_equations, config.times(), warmup=True)
        agree = same_spectrum(peer["eigenvalues"], bgc_eigenvalues(causal))
        cells = [n, 2 * n, fmt_time(peer_time), fmt_time(ours), fmt_time(ours_all),
                 fmt_ratio(ratio(peer_time, ours)) if agree else "not counted",
                 fmt_ratio(ratio(peer_time, ours_all)) if agree else "not counted", "yes" if agree else "NO"]
        table.add(cells, n=n, peer=peer_time, peer_runs=len(peer["seconds"]), bgc_equations=ours,
                  bgc_text_to_equations=ours_all, agree=agree)
        print(f"  peer N={n}: BondGraphTools {peer_time:.3g} s, bgc {ours:.3g} s, same eigenvalues: {agree}",
              flush=True)
        version = peer["version"]
    table.notes += [f"BondGraphTools {version} in its own venv (benchmarks/peer-requirements.txt); bgc in this "
                    "process. Peer runs: median of up to 3 (one at N = 20, where a run takes about half a "
                    f"minute); bgc: median of {config.times()}.",
                    "bgc equations = `derive` on the causal bond graph; text to equations adds parsing, "
                    "elaboration and causality (BondGraphTools starts from a model already built in memory).",
                    f"Eigenvalues of both tools' A matrices agree to {EIGENVALUE_TOLERANCE:g} (relative to the "
                    "largest) before a time counts."]
    section.tables.append(table)
    last = table.data[-1]
    if last["agree"]:
        section.headlines[f"equations vs BondGraphTools (chain N = {last['n']})"] = (
            f"bgc {fmt_ratio(ratio(last['peer'], last['bgc_equations']))} faster "
            f"({fmt_time(last['peer'])} vs {fmt_time(last['bgc_equations'])})")
    return section


if __name__ == "__main__":
    sys.exit(print(run(Config(quick="--quick" in sys.argv, work=Path(tempfile.mkdtemp()))).markdown()))
