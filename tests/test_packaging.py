"""An installed (non-editable) bgc carries every subpackage, the grammar and the templates."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_subpackage_is_packaged():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "bgc").rglob("__init__.py")}
    assert found | {"bgc.grammar", "bgc.library"} == set(config["packages"])
    assert config["package-dir"]["bgc.grammar"] == "grammar"
    assert config["package-data"]["bgc.grammar"] == ["*.lark"]
    assert config["package-dir"]["bgc.library"] == "models/lib"  # the model library, found by `import`
    assert config["package-data"]["bgc.library"] == ["*.bg"]
    assert config["package-data"]["bgc"] == ["templates/**/*"]
    assert sorted(p.name for p in (ROOT / "bgc" / "templates").rglob("*.j2")) == [
        "band.c.j2", "fmi2.c.j2", "inputs.c.j2", "integrator.c.j2", "main.c.j2", "model.c.j2", "model.h.j2",
        "model.py.j2", "modelDescription.xml.j2", "runtime.c.j2"]
