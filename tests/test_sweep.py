"""bgc.sweeps without a cluster: the run sets and their syntax, the kept quantities, the compiled model
as bytes, one batch run in-process, the Dataset and its files, and the command line's errors.

The studies on Dask (LocalCluster, a scheduler and a worker started apart) are in test_sweep_dask.py."""

from __future__ import annotations

import math
import os
import pickle
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import bgc
from bgc import cli
from bgc.sweeps import SweepError, cases, grid, parse_grid, parse_quantity, parse_sample, read_cases
from bgc.sweeps.engine import ModelBytes, Outcome, Settings, batches, run_batch
from bgc.sweeps.quantities import At, EventTime, Final, Reduction, Trajectory
from bgc.sweeps.results import DONE, FAILED, NOT_RUN, assemble, write

ROOT = Path(__file__).resolve().parents[1]
CLUTCH = str(ROOT / "models" / "clutch.bg")


@pytest.fixture(scope="module")
def clutch_bytes():
    return ModelBytes.from_system(bgc.compile_model(CLUTCH), "c")


# ---- run sets ----------------------------------------------------------------------------------

def test_grid_range_is_numpy_linspace_and_axes_multiply():
    runs = parse_grid(["F_c=1000:8000:15", "J2=1,5"])
    assert runs.names == ("F_c", "J2") and len(runs) == 30
    assert runs.axes[0][1] == tuple(np.linspace(1000, 8000, 15))  # bit for bit
    assert runs.parameters(0) == {"F_c": 1000.0, "J2": 1.0} and runs.parameters(1) == {"F_c": 1000.0, "J2": 5.0}
    assert runs.parameters(29) == {"F_c": 8000.0, "J2": 5.0}


@pytest.mark.parametrize("text, message", [
    ("F_c", "--grid expects NAME=..., got 'F_c'"),
    ("F_c=1:2", "--grid F_c '1:2': expected START:STOP:COUNT (e.g. 1000:8000:15) or a list V1,V2,..."),
    ("F_c=1:2:0", "--grid F_c '1:2:0': the count 0 must be a whole number of at least 1"),
    ("F_c=1:2:2.5", "--grid F_c '1:2:2.5': the count 2.5 must be a whole number of at least 1"),
    ("F_c=1,x", "--grid F_c '1,x': 'x' is not a number; expected START:STOP:COUNT or V1,V2,..."),
    ("F_c=1,1e999", "--grid F_c '1,1e999': 1e999 is not a finite number"),
    ("2x=1,2", "--grid '2x=1,2': '2x' is not a name"),
])
def test_grid_errors(text, message):
    with pytest.raises(SweepError) as error:
        parse_grid([text])
    assert error.value.diagnostics[0].message == message


def test_samples_are_fixed_by_the_seed_and_percentages_are_relative():
    a = parse_sample(["L=normal(1e-3, 5%)", "C=uniform(100e-6, 10%)", "R=loguniform(1, 100)"], 2000, 7)
    b = parse_sample(["L=normal(1e-3, 5%)", "C=uniform(100e-6, 10%)", "R=loguniform(1, 100)"], 2000, 7)
    assert np.array_equal(a.values, b.values) and a.seed == 7
    assert not np.array_equal(a.values, parse_sample(["L=normal(1e-3, 5%)", "C=uniform(100e-6, 10%)",
                                                      "R=loguniform(1, 100)"], 2000, 8).values)
    L, C, R = a.values.T
    # 2000 draws: the sample mean of a normal is within 4 standard errors (sd / sqrt(n)) of its mean
    assert abs(L.mean() - 1e-3) < 4 * 5e-5 / math.sqrt(2000)
    assert abs(L.std() - 5e-5) < 0.1 * 5e-5
    assert C.min() >= 90e-6 and C.max() <= 110e-6 and C.max() - C.min() > 0.95 * 20e-6
    assert R.min() >= 1 and R.max() <= 100 and abs(np.log(R).mean() - math.log(10)) < 0.15
    assert a.description == {"L": "normal(0.001, 5%)", "C": "uniform(0.0001, 10%)", "R": "loguniform(1, 100)"}


@pytest.mark.parametrize("text, message", [
    ("L=gauss(1, 2)", "--sample L 'gauss(1, 2)': unknown function 'gauss'; expected one of normal(MEAN, SD or "
                      "SD%), uniform(LOW, HIGH or NOMINAL, HALF-WIDTH%), loguniform(LOW, HIGH)"),
    ("L=normal(1)", "--sample L=normal(1): normal takes two numbers (MEAN, SD or SD%)"),
    ("L=normal(1, -2)", "--sample L=normal(1, -2): the standard deviation must be positive"),
    ("L=uniform(2, 1)", "--sample L=uniform(2, 1): uniform takes LOW < HIGH"),
    ("L=loguniform(0, 1)", "--sample L=loguniform(0, 1): loguniform takes 0 < LOW < HIGH"),
    ("L=normal(1, 2", "--sample L 'normal(1, 2': expected one of normal(MEAN, SD or SD%), uniform(LOW, HIGH or "
                      "NOMINAL, HALF-WIDTH%), loguniform(LOW, HIGH)"),
    ("L=normal(1,, 2)", "--sample L 'normal(1,, 2)': unexpected ',' where an argument was expected"),
    ("L=normal(1 2)", "--sample L 'normal(1 2)': expected ',' between arguments, got '2'"),
    ("L=normal(1; 2)", "--sample L 'normal(1; 2)': unexpected ';' at column 9"),
    ("L=__import__(1, 2)", "--sample L '__import__(1, 2)': unknown function '__import__'; expected one of "
                           "normal(MEAN, SD or SD%), uniform(LOW, HIGH or NOMINAL, HALF-WIDTH%), "
                           "loguniform(LOW, HIGH)"),
])
def test_sample_errors(text, message):
    with pytest.raises(SweepError) as error:
        parse_sample([text], 10, 1)
    assert error.value.diagnostics[0].message == message


def test_cases_from_csv_with_labels(tmp_path):
    table = tmp_path / "runs.csv"
    table.write_text("case,scenario,Q_l\nnone,0,1e-3\nleak,1,2e-3\n\n", encoding="utf-8")
    runs = read_cases(table)
    assert runs.labels == ("none", "leak") and runs.names == ("scenario", "Q_l")
    assert runs.parameters(1) == {"scenario": 1.0, "Q_l": 2e-3}


@pytest.mark.parametrize("text, message", [
    ("a\n", "expected a header of parameter names and at least one row"),
    ("a,b\n1\n", "{path}:2: 1 values for the 2 columns of the header"),
    ("a,b\n1,x\n", "{path}:2: 'x' in column 'b' is not a number"),
    ("a,b\n1,inf\n", "{path}:2: the value of 'b' must be a finite number"),
    ("a,a b\n1,2\n", "column 'a b' of the header is not a parameter name"),
])
def test_cases_errors(tmp_path, text, message):
    table = tmp_path / "runs.csv"
    table.write_text(text, encoding="utf-8")
    with pytest.raises(SweepError) as error:
        read_cases(table)
    expected = f"--cases {message.format(path=table)}" if "{path}" in message else f"--cases {table}: {message}"
    assert error.value.diagnostics[0].message == expected


def test_batches_cover_every_run_once_in_order():
    assert [list(b) for b in batches(5, 1, 2)] == [[0, 1], [2, 3], [4]]
    spread = batches(1000, 2)
    assert len(spread) == 16 and [i for b in spread for i in b] == list(range(1000))


# ---- quantities --------------------------------------------------------------------------------

def test_quantity_syntax():
    assert parse_quantity("omega1") == Final("omega1", "omega1")
    assert parse_quantity("final(J1_disk.p)") == Final("J1_disk.p", "J1_disk.p")
    assert parse_quantity("at(omega2, 5)") == At("omega2_at_5", "omega2", 5.0)
    assert parse_quantity("w=trajectory(omega1)") == Trajectory("w", "omega1")
    assert parse_quantity("t1=event(1)") == EventTime("t1", 1, 1)
    assert parse_quantity("event(1, 2)") == EventTime("event1_2", 1, 2)
    assert parse_quantity("absmax(f1, 50, 60)") == Reduction("absmax_f1", "absmax", "f1", 50.0, 60.0)
    assert parse_quantity("mean(f1)") == Reduction("mean_f1", "mean", "f1", -math.inf, math.inf)


@pytest.mark.parametrize("text, message", [
    ("at(omega1)", "--keep 'at(omega1)': at takes (VAR, T)"),
    ("event(0)", "--keep 'event(0)': event takes whole numbers from 1 (K: the model's K-th event, N: its N-th "
                 "firing)"),
    ("max(f1, 50)", "--keep 'max(f1, 50)': max takes (VAR[, T0, T1])"),
    ("sum(f1)", "--keep 'sum(f1)': unknown function 'sum'; expected one of final(VAR), at(VAR, T), "
                "trajectory(VAR), event(K[, N]), max(VAR[, T0, T1]), min(VAR[, T0, T1]), mean(VAR[, T0, T1]), "
                "absmax(VAR[, T0, T1]), absmin(VAR[, T0, T1])"),
    ("1x=final(a)", "--keep '1x=final(a)': '1x' is not a name"),
])
def test_quantity_errors(text, message):
    with pytest.raises(SweepError) as error:
        parse_quantity(text)
    assert error.value.diagnostics[0].message == message


def test_quantities_of_a_clutch_run(clutch_bytes):
    """On one run at the chapter's F_c = 5000 N: the engagement at t1 = 200/28 s (CASES.md), the
    common velocity after it, the window's open ends, linear interpolation between instants."""
    model = clutch_bytes.load()
    result = bgc.simulate(model, 10.0, rtol=1e-10, atol=1e-10, points=101)
    t1 = 200 / 28  # (w10 - w20) / ((M_R - M2)/J2 + (M_R - M1)/J1), M_R = 0.038 * 5000 = 190 N m
    assert EventTime("t1", 1).value(result) == pytest.approx(t1, rel=1e-9)  # located to the root finder's 1e-15
    assert math.isnan(EventTime("t1b", 1, 2).value(result))  # it sticks once
    # after t1 both turn at the common velocity, accelerated by M1/(J1 + J2) = 200/6 rad/s^2 (eq 12.40)
    w_common = 200 + (200 - 190) * t1  # omega1 rises at (M1 - M_R)/J1 = 10 rad/s^2 while slipping: 271.43
    assert Final("w", "omega1").value(result) == pytest.approx(w_common + 200 / 6 * (10 - t1), rel=1e-8)
    assert Reduction("m", "max", "M_transmitted").value(result) == pytest.approx(190, rel=1e-12)
    # omega2 = 38 t while slipping, linear: interpolation between grid instants is exact up to rounding
    assert At("a", "omega2", 5.05).value(result) == pytest.approx(38 * 5.05, rel=1e-9)
    assert At("a", "omega2", 5.0).value(result) == pytest.approx(190, rel=1e-9)
    trajectory = Trajectory("w", "omega2").value(result, np.linspace(0, 10, 101))
    assert trajectory[:71] == pytest.approx(38 * np.linspace(0, 7, 71), rel=1e-9, abs=1e-9)
    # open window: t0 < t < t1 excludes the instants at its ends
    assert Reduction("m", "max", "omega2", 0, 5).value(result) == pytest.approx(38 * 4.9, rel=1e-9)
    assert Reduction("m", "mean", "omega2", 0, 7.1).value(result) == pytest.approx(38 * 3.55, rel=1e-9)


def test_model_bytes_load_in_a_process_without_the_cache(clutch_bytes, tmp_path):
    """Pickled, the compiled model runs in another process whose cache is empty: nothing is read
    from the client's files."""
    blob = tmp_path / "model.pickle"
    blob.write_bytes(pickle.dumps(clutch_bytes))
    script = ("import pickle, sys, bgc; m = pickle.loads(open(sys.argv[1], 'rb').read()).load(); "
              "print(m.BACKEND, m.library_path.is_relative_to(sys.argv[2]) is False, "
              "repr(float(bgc.simulate(m, 10.0, points=11)['omega1'][-1])))")
    env = {**os.environ, "BGC_CACHE_DIR": str(tmp_path / "empty-cache"), "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", script, str(blob), str(bgc.build.cache_directory())],
                          capture_output=True, text=True, env=env, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    here = bgc.simulate(clutch_bytes.load(), 10.0, points=11)["omega1"][-1]
    assert done.stdout.split() == ["c", "True", repr(float(here))]
    assert not (tmp_path / "empty-cache").exists()


def test_a_failed_run_is_an_outcome_with_its_message():
    """rho = 0 makes the tanks' capacitance infinite: a NaN derivative at t = 0, the others run."""
    fdi = ModelBytes.from_system(bgc.compile_model(str(ROOT / "models" / "two_tank_fdi.bg")), "c")
    settings = Settings(100.0, (Final("f1", "f1"),), points=11)
    outcomes = run_batch(fdi, settings, [(0, {"scenario": 1.0}), (1, {"rho": 0.0}), (2, {"scenario": 0.0})])
    assert [o.index for o in outcomes] == [0, 1, 2]
    assert outcomes[0].error == "" and outcomes[2].error == ""
    assert outcomes[0].values["f1"] == pytest.approx(0, abs=1e-12)  # the leak ended at 60 s
    assert outcomes[1].values == {}
    assert outcomes[1].error.startswith("simulation failed at t = 0 s: der(T1.store.q) = nan (displacement q of C "
                                        "element 'T1.store')")


def test_the_python_backend_ships_its_module_alone():
    model = ModelBytes.from_system(bgc.compile_model(CLUTCH), "python")
    assert model.library is None and pickle.loads(pickle.dumps(model)).load().MODEL_NAME == "clutch"
    settings = Settings(10.0, (EventTime("t1", 1),), points=11, rtol=1e-10, atol=1e-12)
    [outcome] = run_batch(model, settings, [(0, {"F_c": 5000.0})])
    assert outcome.values["t1"] == pytest.approx(200 / 28, rel=1e-8)  # LSODA with its events located by brentq


def test_progress_bar_shows_done_failed_and_time_left():
    import io

    from bgc.cli_sweep import _Bar
    from bgc.sweeps import Progress

    stream = io.StringIO()
    bar = _Bar(stream)
    bar(Progress(40, 10, 2, started=time.monotonic() - 5.0))
    bar.close()
    text = stream.getvalue()
    assert text.startswith("\r[#######.......................] 10/40 runs, 2 failed, ")
    assert text.endswith(" s left   \n") and 14 <= int(text.split("failed, ")[1].split()[0]) <= 16  # 5 s for 10


def test_dataset_layout_and_files(clutch_bytes, tmp_path):
    """A grid's axes are dimensions; a run not finished (interrupted) is NaN with status 2; the
    netCDF file (scipy's writer) reads back identical."""
    model = clutch_bytes.load()
    runs = grid({"F_c": [5000.0, 6000.0], "J2": [5.0, 6.0, 7.0]})
    quantities = (EventTime("t1", 1), Trajectory("w1", "omega1"))
    settings = Settings(10.0, quantities, points=11)
    outcomes = {o.index: o for o in run_batch(clutch_bytes, settings, [(k, runs.parameters(k)) for k in (0, 1, 5)])}
    outcomes[3] = Outcome(3, {}, "simulation failed: example")
    ds = assemble(model, runs, settings, outcomes, interrupted=True)
    assert ds["t1"].dims == ("F_c", "J2") and ds["w1"].dims == ("F_c", "J2", "time")
    assert ds["status"].values.tolist() == [[DONE, DONE, NOT_RUN], [FAILED, NOT_RUN, DONE]]
    assert ds["error"].values[1, 0] == "simulation failed: example"
    assert ds["error"].values[0, 2] == "not run: the study was interrupted"
    assert ds["t1"].values[0, 0] == pytest.approx(200 / 28, rel=1e-7) and math.isnan(ds["t1"].values[1, 0])
    assert ds["t1"].attrs["units"] == "s" and ds["w1"].attrs["units"] == "rad/s"
    assert ds["F_c"].attrs == {"values": "grid of 2 values", "units": "N", "long_name": "contact force"}
    assert ds.attrs["model"] == "clutch" and ds.attrs["interrupted"] == 1 and ds.attrs["parameter M1"] == 200.0
    assert "parameter F_c" not in ds.attrs
    write(ds, tmp_path / "study.nc")
    with xr.open_dataset(tmp_path / "study.nc", engine="scipy") as back:
        assert back.load().identical(ds)
    write(ds, tmp_path / "study.csv")
    lines = (tmp_path / "study.csv").read_text().splitlines()
    assert lines[0] == "F_c,J2,time,t1,w1,status,error" and len(lines) == 1 + 6 * 11


def test_cases_dataset_has_parameters_and_labels_along_run(clutch_bytes):
    model = clutch_bytes.load()
    runs = cases({"F_c": [5000.0, 8000.0]}, labels=["chapter", "firm"])
    settings = Settings(10.0, (EventTime("t1", 1),), points=11)
    outcomes = {o.index: o for o in run_batch(clutch_bytes, settings, [(0, runs.parameters(0)),
                                                                       (1, runs.parameters(1))])}
    ds = assemble(model, runs, settings, outcomes)
    assert ds["t1"].dims == ("run",) and ds["case"].values.tolist() == ["chapter", "firm"]
    assert ds["F_c"].values.tolist() == [5000.0, 8000.0] and ds.attrs["interrupted"] == 0


# ---- the command line's errors (before any cluster starts) ----------------------------------------

def _error(capsys, *arguments) -> str:
    code = cli.main(["sweep", *arguments])
    assert code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize("arguments, message", [
    ([], "give the runs one way: --grid, --cases or --sample"),
    (["--grid", "F_c=1,2", "--sample", "k=normal(1, 2)", "--n", "3"],
     "give the runs one way: --grid, --cases or --sample (got --grid and --sample)"),
    (["--grid", "F_c=1,2", "--n", "3"], "--n is the number of samples: it goes with --sample"),
    (["--sample", "k=normal(1, 2)"], "--sample needs --n, the number of runs"),
    (["--sample", "k=normal(1, 2)", "--n", "0"], "--n must be at least 1, got 0"),
    (["--grid", "F_x=1,2"], "unknown parameter 'F_x'; did you mean 'F_c'? (parameters: M1, M2, J1, J2, F_c, k, "
                            "omega10, omega20)"),
    (["--grid", "F_c=1,2", "--keep", "omega3"],
     "--keep final(omega3): unknown variable 'omega3'; did you mean 'omega2'? (variables: J1_disk.p, J2_disk.p, "
     "omega1, omega2, M_transmitted, M, mode_b, b)"),
    (["--grid", "F_c=1,2", "--keep", "event(2)"],
     "--keep event(2): the model has 1 event (events: 1: when rising(-J1_disk.f + J2_disk.f) (line 64))"),
    (["--grid", "F_c=1,2", "--keep", "at(omega1, 11)"],
     "--keep at(omega1, 11): the time 11 s is outside the run [0, 10] s"),
    (["--grid", "F_c=1,2", "--keep", "F_c=max(omega1)"],
     "--keep: the name 'F_c' is taken by the study's table; name the quantity (NAME=...)"),
    (["--grid", "F_c=1,2", "--keep", "omega1", "--keep", "trajectory(omega1)"],
     "--keep: two quantities are named 'omega1'; name one of them (NAME=...)"),
    (["--grid", "F_c=1,2", "-o", "study.xlsx"], "-o study.xlsx: unknown format '.xlsx'; expected one of .nc, .csv, "
                                                ".parquet"),
    (["--grid", "F_c=1,2", "--workers", "0"], "--workers must be at least 1, got 0"),
    (["--grid", "F_c=1,2", "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"],
     "--workers sizes the LocalCluster; an existing --scheduler has its own workers"),
])
def test_cli_errors(capsys, arguments, message):
    keep = [] if "--keep" in arguments else ["--keep", "omega1"]
    stderr = _error(capsys, CLUTCH, "--t-end", "10", *keep, *arguments)
    assert stderr == f"bgc: error: {message}\n1 error generated.\n"


def test_cli_parquet_needs_pyarrow(capsys, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name in ("pyarrow", "fastparquet") else real(name, *a))
    stderr = _error(capsys, CLUTCH, "--t-end", "10", "--keep", "omega1", "--grid", "F_c=1,2", "-o", "s.parquet")
    assert stderr == ("bgc: error: -o s.parquet: writing Parquet needs pyarrow (pip install pyarrow); .nc and .csv "
                      "need nothing more\n1 error generated.\n")


def test_cli_without_the_sweep_extra_says_what_to_install(capsys, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "distributed" else real(name, *a))
    stderr = _error(capsys, CLUTCH, "--t-end", "10", "--keep", "omega1", "--grid", "F_c=1,2")
    assert stderr == ("bgc: error: bgc sweep needs distributed (dask.distributed runs the study, xarray holds its "
                      "results): pip install 'bgc[sweep]'\n1 error generated.\n")


def test_cli_interrupted_writes_what_finished_and_exits_130(capsys, monkeypatch, tmp_path):
    """Ctrl-C during the study (here: the engine reports an interrupt after run 0): the finished run
    is written, the others are marked not run, and the exit status is 130."""
    from bgc.sweeps import engine

    def interrupted(model, settings, runs, **_):
        return {0: run_batch(model, settings, [(0, runs[0])])[0]}, True

    monkeypatch.setattr(engine, "run_study", interrupted)
    monkeypatch.setattr("bgc.sweeps.run_study", interrupted)
    out = tmp_path / "part.nc"
    code = cli.main(["sweep", CLUTCH, "--t-end", "10", "--grid", "F_c=5000,6000,7000", "--keep", "t1=event(1)",
                     "--points", "11", "-o", str(out)])
    assert code == 130
    assert capsys.readouterr().err == (f"bgc: 1 of 3 runs, 0 failed: written to {out}\n"
                                       "bgc: interrupted: the runs that finished are kept\n")
    with xr.open_dataset(out, engine="scipy") as back:
        assert back["status"].values.tolist() == [DONE, NOT_RUN, NOT_RUN] and back.attrs["interrupted"] == 1
        assert float(back["t1"][0]) == pytest.approx(200 / 28, rel=1e-7)


def test_cli_a_scheduler_that_is_not_there(capsys, monkeypatch):
    from bgc.sweeps import engine

    monkeypatch.setattr(engine, "CONNECT_TIMEOUT", "1s")
    stderr = _error(capsys, CLUTCH, "--t-end", "10", "--keep", "omega1", "--grid", "F_c=1,2", "--scheduler",
                    "tcp://127.0.0.1:9")
    assert stderr.startswith("bgc: error: --scheduler tcp://127.0.0.1:9: cannot connect to a Dask scheduler there (")
    assert stderr.endswith(")\n1 error generated.\n")
