"""The shipped model library and the search path of ``import`` (bgc/library.py).

The lag k/(tau s + 1) of the library, k = 2, tau = 0.5 s, driven by a constant input W from
y(0) = 0, gives y = k W (1 - e^(-t/tau)); runs at rtol 1e-10, so 1e-7 relative is far above
the integration error.
"""

from __future__ import annotations

import math

import pytest

import bgc
from bgc.library import library_directory, search_path

LAGGED = """\
import "control.bg"
model lagged "the shipped library's first-order lag, driven by the input w"
  input w = 1 "the lag's input"
  lag f: k = 2, tau = 0.5, u = w
  output y = f.y "the lag's output"
end
"""


def test_the_library_is_found_in_the_source_tree():
    folder = library_directory()
    assert folder is not None and {p.name for p in folder.glob("*.bg")} >= {"control.bg", "hydraulics.bg",
                                                                             "thermal.bg"}
    assert search_path()[-1] == str(folder)


def test_an_import_not_next_to_the_model_comes_from_the_library(tmp_path, monkeypatch):
    monkeypatch.delenv("BGC_PATH", raising=False)
    (tmp_path / "lagged.bg").write_text(LAGGED)
    model = bgc.load_compiled(bgc.compile_model(str(tmp_path / "lagged.bg")))
    run = bgc.simulate(model, 1.0, inputs={"w": 3.0}, rtol=1e-10, atol=1e-12)
    assert run["y"][-1] == pytest.approx(2 * 3.0 * (1 - math.exp(-2.0)), rel=1e-7)


def test_bgc_path_comes_before_the_library_and_the_importer_folder_before_both(tmp_path, monkeypatch):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "control.bg").write_text('model lag "a lag of my own"\n  param k = 1\n  param tau = 1 [s]\n'
                                     '  input u = 0\n  der(y) = (k * u - y) / tau\n  signal z = -y\nend\n')
    (tmp_path / "lagged.bg").write_text(LAGGED.replace("output y = f.y", "output y = f.z"))
    monkeypatch.setenv("BGC_PATH", str(mine))
    assert bgc.compile_model(str(tmp_path / "lagged.bg")).outputs[0].target.name == "y"  # f.z exists: mine
    monkeypatch.delenv("BGC_PATH")
    with pytest.raises(bgc.BgcError, match="z"):  # the library's lag has no signal z
        bgc.compile_model(str(tmp_path / "lagged.bg"))
    (tmp_path / "control.bg").write_text((mine / "control.bg").read_text())
    assert bgc.compile_model(str(tmp_path / "lagged.bg")).outputs  # next to the model: found first
