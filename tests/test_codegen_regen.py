"""The golden-file machinery: write-on-change, compare_tree, and ``python -m tools.regen``."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import pytest
import test_codegen_systems as systems

from bgc.codegen import compile_system, write_files
from tools import regen


def test_write_files_touches_only_changed_files(tmp_path):
    files = compile_system(systems.rlc(), "all")
    assert write_files(tmp_path, files) == ["rlc.c", "rlc.h", "rlc.py"]
    assert write_files(tmp_path, files) == []
    changed = dict(files, **{"rlc.h": files["rlc.h"] + "\n"})
    assert write_files(tmp_path, changed) == ["rlc.h"]
    (tmp_path / "old.c").write_text("stale")
    assert write_files(tmp_path, files, remove_stale=True) == ["rlc.h", "old.c"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rlc.c", "rlc.h", "rlc.py"]


def test_compare_tree_reports_a_hand_edited_file_as_a_unified_diff(tmp_path):
    files = compile_system(systems.rlc(), "all")
    write_files(tmp_path, files)
    assert regen.compare_tree(tmp_path, files) == []
    edited = (tmp_path / "rlc.py").read_text().replace("b4__e = R*b2__f", "b4__e = 2*R*b2__f")
    (tmp_path / "rlc.py").write_text(edited)
    differences = regen.compare_tree(tmp_path, files)
    assert len(differences) == 1
    diff = differences[0]
    assert diff.startswith(f"--- {(tmp_path / 'rlc.py').as_posix()} (golden)\n+++ ")
    assert "\n-    b4__e = 2*R*b2__f  # R R1: e4 = R * f4" in diff
    assert "\n+    b4__e = R*b2__f  # R R1: e4 = R * f4" in diff


def test_compare_tree_reports_missing_and_unexpected_files(tmp_path):
    files = compile_system(systems.rlc(), "all")
    write_files(tmp_path, {"rlc.py": files["rlc.py"], "notes.txt": "hand-written"})
    differences = regen.compare_tree(tmp_path, files)
    assert differences == [f"{tmp_path / 'notes.txt'}: unexpected file (no longer generated)",
                           f"{tmp_path / 'rlc.c'}: missing golden file",
                           f"{tmp_path / 'rlc.h'}: missing golden file"]
    absent = tmp_path / "absent"
    assert regen.compare_tree(absent, {"a.py": ""}) == [f"{absent / 'a.py'}: missing golden file"]


def test_compare_tree_limits_the_diff(tmp_path):
    write_files(tmp_path, {"a.py": "".join(f"line {i}\n" for i in range(100))})
    diff = regen.compare_tree(tmp_path, {"a.py": "".join(f"LINE {i}\n" for i in range(100))}, max_lines=10)[0]
    assert len(diff.splitlines()) == 11 and diff.endswith("more diff lines)")


def _fake_models(tmp_path: Path):
    """Two .bg files and a compile_file that maps them to hand-built systems (no front end needed)."""
    models = tmp_path / "models"
    models.mkdir()
    for name in ("rlc", "tanks"):
        (models / f"{name}.bg").write_text(f"model {name}\nend\n")
    (models / "lib").mkdir()  # library files below models/ are not compiled
    (models / "lib" / "parts.bg").write_text("")
    calls = []

    def compile_file(path: str):
        calls.append(path)
        return systems.build(Path(path).stem)

    return models, compile_file, calls


def test_regenerate_writes_then_check_passes_then_catches_an_edit(tmp_path, capsys):
    models, compile_file, calls = _fake_models(tmp_path)
    generated = tmp_path / "generated"
    assert regen.regenerate(models, generated, check=True, compile_file=compile_file) == 1  # no goldens yet
    assert "missing golden file" in capsys.readouterr().out
    assert not generated.exists()  # the check never creates goldens
    assert regen.regenerate(models, generated, check=False, compile_file=compile_file) == 0
    assert sorted(p.relative_to(generated).as_posix() for p in generated.rglob("*.*")) == [
        "rlc/rlc.c", "rlc/rlc.h", "rlc/rlc.py", "tanks/tanks.c", "tanks/tanks.h", "tanks/tanks.py"]
    assert calls[-2:] == [(models / "rlc.bg").as_posix(), (models / "tanks.bg").as_posix()]
    capsys.readouterr()
    assert regen.regenerate(models, generated, check=False, compile_file=compile_file) == 0
    assert capsys.readouterr().out == ""  # nothing changed, nothing written
    assert regen.regenerate(models, generated, check=True, compile_file=compile_file) == 0
    header = generated / "tanks" / "tanks.h"
    header.write_text(header.read_text().replace("#define TANKS_N_STATES 2", "#define TANKS_N_STATES 3"))
    assert regen.regenerate(models, generated, check=True, compile_file=compile_file) == 1
    out = capsys.readouterr().out
    assert "-#define TANKS_N_STATES 3\n+#define TANKS_N_STATES 2" in out
    assert out.rstrip().endswith(f"1 generated file(s) differ: {regen.HINT}")


def test_check_reports_goldens_without_a_model(tmp_path, capsys):
    models, compile_file, _ = _fake_models(tmp_path)
    generated = tmp_path / "generated"
    regen.regenerate(models, generated, check=False, compile_file=compile_file)
    (generated / "removed_model").mkdir()
    assert regen.regenerate(models, generated, check=True, compile_file=compile_file) == 1
    assert "removed_model: golden directory without a model" in capsys.readouterr().out


def test_main_uses_the_pipeline(tmp_path, monkeypatch, capsys):
    models, compile_file, _ = _fake_models(tmp_path)
    monkeypatch.setitem(sys.modules, "bgc.pipeline", types.SimpleNamespace(compile_file=compile_file))
    generated = tmp_path / "generated"
    argv = ["--models", str(models), "--out", str(generated)]
    assert regen.main(argv) == 0
    assert regen.main([*argv, "--check"]) == 0
    (generated / "rlc" / "rlc.c").write_text("/* edited */\n")
    assert regen.main([*argv, "--check"]) == 1
    assert "+++ " in capsys.readouterr().out


def test_main_without_the_pipeline_exits_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "bgc.pipeline", None)
    assert regen.main(["--models", str(tmp_path), "--out", str(tmp_path)]) == 2
    assert "pipeline is not available" in capsys.readouterr().err


@pytest.mark.parametrize("name", systems.SYSTEMS)
def test_regenerated_output_is_stable(name):
    """Generating the same system twice in one process gives the same bytes (no hidden state)."""
    assert compile_system(systems.build(name), "all") == compile_system(systems.build(name), "all")
