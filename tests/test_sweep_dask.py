"""Studies on Dask: the chapter's clutch and FDI examples across a study, failed runs, and the same
table from a LocalCluster of 1 and of 2 worker processes and from a scheduler and a worker started
as separate programs (``python -m dask scheduler`` / ``worker``) -- by the API and by ``bgc sweep``.

Small on purpose (a shared 2-core machine): a dozen short runs per study, one thread per worker,
every cluster closed and every process ended whatever the outcome."""

from __future__ import annotations

import contextlib
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from distributed import Client, LocalCluster

import bgc
from bgc.sweeps import cases, grid, parse_sample

ROOT = Path(__file__).resolve().parents[1]
CLUTCH = str(ROOT / "models" / "clutch.bg")
FDI = str(ROOT / "models" / "two_tank_fdi.bg")


@contextlib.contextmanager
def local_cluster(workers: int):
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0")
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


@pytest.fixture(scope="module")
def one_worker():
    """A LocalCluster of one worker process shared by the tests that need no other."""
    with local_cluster(1) as client:
        yield client


@pytest.fixture(scope="module")
def external_scheduler(tmp_path_factory):
    """A scheduler and one worker as programs of their own on localhost; the worker runs elsewhere
    (its own working directory, temporary directory and bgc cache): it gets the model as bytes."""
    where = tmp_path_factory.mktemp("dask")
    address_file = where / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    worker_env = {**env, "BGC_CACHE_DIR": str(where / "worker-cache"), "TMPDIR": str(where)}
    processes = []
    try:
        processes.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", str(address_file)], cwd=where, env=env, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL))
        _wait_for(address_file, processes[0])
        import json

        address = json.loads(address_file.read_text())["address"]
        (where / "worker").mkdir()
        processes.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "worker", address, "--nthreads", "1", "--nworkers", "1",
             "--no-dashboard", "--local-directory", str(where / "worker")], cwd=where / "worker", env=worker_env,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(1, timeout=120)
        yield address
    finally:
        for process in reversed(processes):
            process.terminate()
        for process in reversed(processes):
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(timeout=20)


def _wait_for(path: Path, process: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        if process.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f"the dask scheduler did not start (exit {process.poll()})")
        time.sleep(0.2)
    time.sleep(0.5)  # the file is written whole before the scheduler listens? give it a moment


# ---- the chapter's examples across a study -----------------------------------------------------

def clutch_t1(F_c: float, M1=200.0, M2=0.0, J1=1.0, J2=5.0, k=0.038, w10=200.0, w20=0.0) -> float:
    """CASES.md 12.6: t1 = (w10 - w20)/((M_R - M2)/J2 + (M_R - M1)/J1), M_R = k F_c; the disks never
    stick (NaN) when the slip does not shrink or not before the run's end."""
    M_R = k * F_c
    rate = (M_R - M2) / J2 + (M_R - M1) / J1
    t1 = (w10 - w20) / rate if rate > 0 else math.inf
    return t1 if t1 <= 10.0 else math.nan


def test_clutch_engagement_time_over_a_grid_of_contact_force(one_worker):
    """t1 over F_c = 3000 ... 8000 N against the closed form; below M_R = 166.7 N m (F_c = 4386 N)
    the clutch never engages.  The chapter's point, F_c = 5000 N, is 7.143 s."""
    study = bgc.sweep(CLUTCH, grid({"F_c": np.linspace(3000, 8000, 11)}),
                      ["t1=event(1)", "w=at(omega1, 10)", "max(M_transmitted)"], t_end=10.0, rtol=1e-10,
                      atol=1e-10, points=101, client=one_worker)
    expected = np.array([clutch_t1(F) for F in study["F_c"].values])
    assert np.isnan(study["t1"].values).tolist() == np.isnan(expected).tolist() == [True] * 4 + [False] * 7
    # the event is located by root finding on the runtime's dense output: far below the 1e-10 tolerance
    assert study["t1"].values[4:] == pytest.approx(expected[4:], rel=1e-9)
    assert float(study["t1"].sel(F_c=5000.0)) == pytest.approx(7.143, rel=1e-4)  # the chapter's number
    assert study["max_M_transmitted"].values == pytest.approx(0.038 * study["F_c"].values, rel=1e-12)
    assert (study["status"] == 0).all() and study.attrs["run_set"] == "grid"


def test_fdi_residual_signature_table(one_worker):
    """12.11: which residuals a fault moves (|f| > 1e-6 m^3/s inside the fault window 50 < t < 60 s):
    none -> (0, 0), leakage from tank 1 -> (1, 0) with f1 = Q_l, blockage of valve 1 -> (1, 1) with
    f1 = -f2; and a run that fails (rho = 0: no tank capacitance) is recorded, the study goes on."""
    runs = cases({"scenario": [0, 1, 2, 0], "rho": [780, 780, 780, 0]}, labels=["none", "leak", "blockage", "broken"])
    keep = ["f1_max=absmax(f1, 50, 60)", "f2_max=absmax(f2, 50, 60)", "f1_min=absmin(f1, 50, 60)",
            "f2_min=absmin(f2, 50, 60)", "f1_after=absmax(f1, 60, 100)", "sum_max=absmax(f1, 0, 100)"]
    study = bgc.sweep(FDI, runs, keep, t_end=100.0, atol=1e-12, points=1001, client=one_worker, batch_size=1)
    table = study.set_coords("case").swap_dims(run="case")
    signature = {case: (int(table["f1_max"].sel(case=case) > 1e-6), int(table["f2_max"].sel(case=case) > 1e-6))
                 for case in ("none", "leak", "blockage")}
    assert signature == {"none": (0, 0), "leak": (1, 0), "blockage": (1, 1)}
    leak = table.sel(case="leak")
    assert float(leak["f1_min"]) == pytest.approx(1e-3, rel=1e-9) and float(leak["f1_max"]) == pytest.approx(1e-3,
                                                                                                            rel=1e-9)
    assert float(leak["f1_after"]) < 1e-12 and float(leak["f2_max"]) < 1e-12  # chapter: back to 0 at 60 s, f2 = 0
    none = table.sel(case="none")
    assert float(none["f1_max"]) < 1e-12 and float(none["f2_max"]) < 1e-12
    blockage = table.sel(case="blockage")
    assert float(blockage["f1_min"]) > 1e-6 and float(blockage["f2_min"]) > 1e-6  # throughout the window
    broken = table.sel(case="broken")
    assert int(broken["status"]) == 1 and math.isnan(float(broken["f1_max"]))
    assert str(broken["error"].values).startswith("simulation failed at t = 0 s: der(T1.store.q) = nan")
    assert study["status"].values.tolist() == [0, 0, 0, 1]


def test_ctrl_c_keeps_the_runs_that_finished(one_worker):
    """An interrupt (here raised by the progress callback after the first batch) ends the study:
    the finished runs are kept, the others are marked not run, and the Dataset says so."""
    seen = []

    def interrupt(progress):
        seen.append((progress.done, progress.failed, progress.total))
        raise KeyboardInterrupt

    study = bgc.sweep(CLUTCH, grid({"F_c": np.linspace(5000, 8000, 6)}), ["t1=event(1)"], t_end=10.0, points=11,
                      client=one_worker, batch_size=2, progress=interrupt)
    assert seen == [(2, 0, 6)] and study.attrs["interrupted"] == 1
    status = study["status"].values.tolist()
    assert sorted(status) == [0, 0, 2, 2, 2, 2]
    finished = study["status"].values == 0
    assert np.allclose(study["t1"].values[finished], [clutch_t1(F) for F in study["F_c"].values[finished]], rtol=1e-7)
    assert np.isnan(study["t1"].values[~finished]).all()
    assert set(study["error"].values[~finished]) == {"not run: the study was interrupted"}


def test_a_task_that_fails_on_the_cluster_fails_its_runs_only(one_worker):
    """A library that does not load on the worker (bytes that are no shared library) makes its tasks
    raise there: each run of theirs is recorded as failed with the reason, none is lost."""
    import dataclasses

    from bgc.sweeps.engine import ModelBytes, Settings, run_study
    from bgc.sweeps.quantities import Final

    good = ModelBytes.from_system(bgc.compile_model(CLUTCH), "c")
    broken = dataclasses.replace(good, library=b"not a shared library", digest="")
    assert broken.digest != good.digest
    outcomes, interrupted = run_study(broken, Settings(10.0, (Final("omega1", "omega1"),), points=11),
                                      [{"F_c": 5000.0}, {"F_c": 6000.0}, {"F_c": 7000.0}], client=one_worker,
                                      batch_size=2)
    assert not interrupted and sorted(outcomes) == [0, 1, 2]
    for outcome in outcomes.values():
        assert outcome.values == {} and outcome.error.startswith("the task failed on the cluster: OSError: ")


# ---- the same table on every cluster -----------------------------------------------------------

def _sampled_study():
    runs = parse_sample(["F_c=normal(6000, 10%)", "J2=uniform(5, 20%)"], 12, 3)
    return bgc.sweeps.prepare(CLUTCH, runs, ["t1=event(1)", "omega1", "w2=trajectory(omega2)", "mean(M)"],
                              t_end=10.0, points=21)


def test_same_results_on_one_two_and_separately_started_workers(one_worker, external_scheduler):
    study = _sampled_study()
    one = study.run(client=one_worker)
    with local_cluster(2) as client:
        two = study.run(client=client, batch_size=1)  # twelve tasks finishing in any order
    apart = study.run(scheduler=external_scheduler, batch_size=5)
    assert one.identical(two) and one.identical(apart)
    assert (one["status"] == 0).all() and one["w2"].dims == ("run", "time") and one.attrs["seed"] == 3
    # and the numbers are the runs': t1 from the closed form with each run's J2
    expected = [clutch_t1(F, J2=J2) for F, J2 in zip(one["F_c"].values, one["J2"].values, strict=True)]
    assert np.allclose(one["t1"].values, expected, rtol=1e-7, equal_nan=True)


def test_cli_on_the_local_default_and_on_a_scheduler(external_scheduler, tmp_path):
    """``bgc sweep`` as a program: its LocalCluster (one worker) and the scheduler started apart give
    the same netCDF content; the CSV table prints without -o."""
    command = [sys.executable, "-m", "bgc", "sweep", CLUTCH, "--t-end", "10", "--grid", "F_c=4000:8000:5",
               "--grid", "J2=4,5", "--keep", "t1=event(1)", "--keep", "omega1", "--points", "11"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    local = subprocess.run([*command, "--workers", "1", "-o", str(tmp_path / "local.nc")], capture_output=True,
                           text=True, env=env, timeout=300)
    assert local.returncode == 0, local.stderr
    assert local.stderr.endswith(f"bgc: 10 of 10 runs, 0 failed: written to {tmp_path / 'local.nc'}\n")
    remote = subprocess.run([*command, "--scheduler", external_scheduler], capture_output=True, text=True, env=env,
                            timeout=300)
    assert remote.returncode == 0, remote.stderr
    with xr.open_dataset(tmp_path / "local.nc", engine="scipy") as back:
        study = back.load()
    assert study["t1"].dims == ("F_c", "J2") and study["t1"].attrs["units"] == "s"
    lines = remote.stdout.splitlines()
    assert lines[0] == "F_c,J2,t1,omega1,status,error" and len(lines) == 11
    for line in lines[1:]:
        F_c, J2, t1, omega1 = (float(v) if v else math.nan for v in line.split(",")[:4])
        stored = study.sel(F_c=F_c, J2=J2)
        assert repr(float(stored["omega1"])) == repr(omega1)  # the same bits from both clusters
        assert np.isnan(t1) == np.isnan(float(stored["t1"])) and (np.isnan(t1) or float(stored["t1"]) == t1)
        assert np.isnan(t1) or t1 == pytest.approx(clutch_t1(F_c, J2=J2), rel=1e-7)


# ---- the examples (examples/sweep_clutch.py, examples/fdi_cases.csv), on the scheduler started apart --

def test_clutch_example_reproduces_the_closed_form(external_scheduler):
    done = subprocess.run([sys.executable, "examples/sweep_clutch.py", "--count", "8", "--scheduler",
                           external_scheduler], cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, done.stderr
    header, *rows = done.stdout.splitlines()
    assert header.split() == ["F_c", "[N]", "t1", "study", "[s]", "t1", "closed", "form", "[s]"]
    forces = [float(row.split()[0]) for row in rows]
    assert forces == pytest.approx(list(np.linspace(1000, 8000, 8)), abs=0.05)
    for row in rows:
        F_c, study, closed = row.split()
        expected = clutch_t1(float(F_c))
        assert closed == ("never" if math.isnan(expected) else f"{expected:.6f}")
        assert study == closed  # six decimals: the event is located far more precisely than that
    assert [row.split()[1] == "never" for row in rows] == [True] * 4 + [False] * 4  # 5000, 6000, 7000, 8000 N


def test_fdi_example_cases_give_the_chapters_signature_table(external_scheduler):
    command = [sys.executable, "-m", "bgc", "sweep", FDI, "--t-end", "100", "--cases", "examples/fdi_cases.csv",
               "--keep", "f1=absmax(f1, 50, 60)", "--keep", "f2=absmax(f2, 50, 60)", "--atol", "1e-12",
               "--scheduler", external_scheduler]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, done.stderr
    header, *rows = done.stdout.splitlines()
    assert header == "run,scenario,case,f1,f2,status,error"
    table = {row.split(",")[2]: [float(v) for v in row.split(",")[3:5]] for row in rows}
    signature = {case: tuple(int(v > 1e-6) for v in values) for case, values in table.items()}
    assert signature == {"none": (0, 0), "leak": (1, 0), "blockage": (1, 1)}  # Figs. 12.70-12.74
    assert table["leak"][0] == pytest.approx(1e-3, rel=1e-9)  # f1 = Q_l
