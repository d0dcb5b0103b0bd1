"""The units of an FMU: ``UnitDefinitions`` with the SI base units of every unit a variable has.

FMI 2.0 (section 2.2.2) writes a unit as the exponents of kg, m, s, A, K, mol, cd and rad and a
factor and offset: value in base units = factor * value in the unit + offset.  bgc computes them
from pint, name by name through its own unit syntax (``bgc.units.base_unit``); the tests here
compute them again from pint directly, parsing the whole unit text with pint's own parser and
converting 0 and 1 of it to base units, and compare.  Factors agree to 1e-12 relative: both sides
multiply the same decimal factors of pint, in different orders, so they may differ in the last
bits, and no more.  FMPy validates every model description (the FMI 2.0 schema, and that every
variable's unit is defined); one model with customary units (``rpm``, ``degC``, ``bar``,
``percent``) is built and validated as an FMU.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pint
import pytest

fmpy = pytest.importorskip("fmpy", reason="the FMU tests need FMPy: pip install 'bgc[dev]'")

from fmpy.validation import validate_fmu  # noqa: E402

from bgc import fmi as bgc_fmi  # noqa: E402
from bgc.codegen.fmi import fmu_sources  # noqa: E402
from bgc.pipeline import compile_file  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CHAPTER = sorted(p.stem for p in (ROOT / "models").glob("*.bg"))
#: pint's base units and FMI's attribute for each; FMI has no others
PINT_BASE = {"kilogram": "kg", "meter": "m", "second": "s", "ampere": "A", "kelvin": "K", "mole": "mol",
             "candela": "cd", "radian": "rad"}
FACTOR_RTOL = 1e-12  # see the module docstring

UNITED = """
model united_fmu "a DC motor with customary units on its parameters and outputs"
  param U0 = 12 [V]
  param duty = 50 [percent]
  param J = 0.01 [kg*m^2]
  param b = 0.1 [N*m*s]
  param K = 0.01 [N*m/A]
  param R = 1 [Ohm]
  param L = 0.5 [H]
  param T_amb = 20 [degC]
  param p_set = 1.5 [bar]
  param warming = 0.1 [K/s]
  Se  supply: e = U0
  1   armature
  R   resistance = R
  I   inductance = L
  GY  emf = K
  1   rotor
  I   inertia = J
  R   friction = b
  bond supply -> armature
  bond armature -> resistance
  bond armature -> inductance
  bond armature -> emf
  bond emf -> rotor
  bond rotor -> inertia
  bond rotor -> friction
  output omega = rotor.f [rad/s], n = rotor.f * 60 / (2 * pi) [rpm]
  output T = T_amb + warming * t [degC], p = p_set [bar], d = duty [percent]
end
"""


@pytest.fixture(scope="module")
def registry() -> pint.UnitRegistry:
    units = pint.UnitRegistry()
    units.define("@alias ohm = Ohm")  # bgc's ASCII spelling of the ohm, which pint lacks
    return units


@pytest.fixture(scope="module")
def united(tmp_path_factory):
    path = tmp_path_factory.mktemp("united") / "united_fmu.bg"
    path.write_text(UNITED, encoding="utf-8")
    return compile_file(str(path))


#: bgc's texts of a dimensionless unit ([-] as declared, 1 as computed) and pint's
DIMENSIONLESS = {"-": "dimensionless", "1": "dimensionless"}


def expected_base(registry: pint.UnitRegistry, text: str) -> dict[str, float] | None:
    """FMI's BaseUnit attributes of ``text``, from pint alone (defaults included); None if an
    exponent is not an integer, which FMI 2.0 cannot write."""
    text = re.sub(r"sqrt\(([^()]*)\)", r"(\1)**0.5", DIMENSIONLESS.get(text, text))  # pint has no sqrt()
    zero = registry.Quantity(0, text).to_base_units()
    one = registry.Quantity(1, text).to_base_units()
    attributes = {name: 0.0 for name in PINT_BASE.values()}
    for base, power in one.unit_items():
        attributes[PINT_BASE[base]] = float(power)
    if any(e != int(e) for e in attributes.values()):
        return None
    attributes["factor"] = one.magnitude - zero.magnitude
    attributes["offset"] = zero.magnitude
    return attributes


def written_base(unit: ET.Element) -> dict[str, float] | None:
    """The BaseUnit attributes of one ``<Unit>``, with the schema's defaults for those left out."""
    base = unit.find("BaseUnit")
    if base is None:
        return None
    assert set(base.attrib) <= {*PINT_BASE.values(), "factor", "offset"}
    attributes = {name: float(base.get(name, 0)) for name in PINT_BASE.values()}
    attributes["factor"] = float(base.get("factor", 1))
    attributes["offset"] = float(base.get("offset", 0))
    assert all(attributes[n] == int(attributes[n]) for n in PINT_BASE.values())  # xs:int exponents
    return attributes


def units_of(description: str) -> dict[str, ET.Element]:
    root = ET.fromstring(description)
    return {u.get("name"): u for u in root.iter("Unit")}


def variable_units(description: str) -> dict[str, str | None]:
    root = ET.fromstring(description)
    return {v.get("name"): v.find("Real").get("unit") for v in root.iter("ScalarVariable")}


def assert_same_base(written: dict[str, float] | None, expected: dict[str, float] | None, text: str) -> None:
    if expected is None or written is None:
        assert written is expected is None, text
        return
    exponents = list(PINT_BASE.values())
    assert {n: written[n] for n in exponents} == {n: expected[n] for n in exponents}, text
    assert math.isclose(written["factor"], expected["factor"], rel_tol=FACTOR_RTOL), text
    assert math.isclose(written["offset"], expected["offset"], rel_tol=FACTOR_RTOL, abs_tol=1e-12), text


# ---- a model with customary units -------------------------------------------------------------


def test_every_variable_names_its_unit(united):
    units = variable_units(fmu_sources(united)["modelDescription.xml"])
    assert units == {
        "inductance.p": "V*s", "inertia.p": "N*m*s", "der(inductance.p)": "V", "der(inertia.p)": "N*m",
        "U0": "V", "duty": "percent", "J": "kg*m^2", "b": "N*m*s", "K": "N*m/A", "R": "Ohm", "L": "H",
        "T_amb": "degC", "p_set": "bar", "warming": "K/s",
        "omega": "rad/s", "n": "rpm", "T": "degC", "p": "bar", "d": "percent"}


def test_the_customary_units_in_base_units(united):
    """The numbers the task of an importer needs: rpm, degC, bar and percent, written out."""
    units = units_of(fmu_sources(united)["modelDescription.xml"])
    base = {name: units[name].find("BaseUnit").attrib for name in ("V", "kg*m^2", "rpm", "degC", "bar", "percent")}
    assert base["V"] == {"kg": "1", "m": "2", "s": "-3", "A": "-1"}
    assert base["kg*m^2"] == {"kg": "1", "m": "2"}
    assert base["rpm"] == {"s": "-1", "rad": "1", "factor": repr(2 * math.pi / 60)}
    assert base["degC"] == {"K": "1", "offset": "273.15"}
    assert base["bar"] == {"kg": "1", "m": "-1", "s": "-2", "factor": "100000.0"}
    assert base["percent"] == {"factor": "0.01"}


def test_every_unit_agrees_with_pint(united, registry):
    units = units_of(fmu_sources(united)["modelDescription.xml"])
    assert sorted(units) == sorted(set(variable_units(fmu_sources(united)["modelDescription.xml"]).values()))
    for text, unit in units.items():
        assert_same_base(written_base(unit), expected_base(registry, text), text)


def test_the_fmu_with_units_validates(united, tmp_path):
    path, _ = bgc_fmi.export_fmu(united, tmp_path)
    assert validate_fmu(str(path)) == []
    model = fmpy.read_model_description(str(path), validate=True)
    definitions = {u.name: u.baseUnit for u in model.unitDefinitions}
    assert definitions["rpm"].rad == 1 and definitions["rpm"].s == -1
    assert math.isclose(definitions["rpm"].factor, 2 * math.pi / 60, rel_tol=FACTOR_RTOL)
    assert definitions["degC"].offset == 273.15 and definitions["percent"].factor == 0.01
    assert {v.name: v.unit for v in model.modelVariables}["der(inertia.p)"] == "N*m"


# ---- the chapter models -------------------------------------------------------------------------


@pytest.mark.parametrize("model", CHAPTER)
def test_chapter_model_description_carries_its_units(model, registry, tmp_path):
    """Every continuous variable has a unit (modes, the discrete flags, have none), every unit is
    defined with pint's base units, and FMPy validates the description."""
    description = fmu_sources(compile_file(str(ROOT / "models" / f"{model}.bg")))["modelDescription.xml"]
    root = ET.fromstring(description)
    missing = [v.get("name") for v in root.iter("ScalarVariable")
               if v.get("variability") != "discrete" and v.find("Real").get("unit") is None]
    assert missing == []
    units = units_of(description)
    assert sorted(units) == sorted({u for u in variable_units(description).values() if u})
    for text, unit in units.items():
        assert_same_base(written_base(unit), expected_base(registry, text), text)
    assert model != "heated_tank" or units["sqrt(kg*m)"].find("BaseUnit") is None  # the valve's kg^(1/2)
    path = tmp_path / "modelDescription.xml"
    path.write_text(description, encoding="utf-8")
    fmpy.read_model_description(str(path), validate=True)  # raises on a schema or unit problem
