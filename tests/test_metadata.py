"""FMU metadata for other tools: FMI XSD (fmpy's schemas), a second checker
(fmu-manipulation-toolbox), unit definitions, version and generation tool."""
from pathlib import Path
import zipfile

import fmpy
import pytest
from fmpy import read_model_description
from lxml import etree

NAMES = ["IWIPPlant", "AdaptiveIDAPBC"]


def _fmi_version(path):
    with zipfile.ZipFile(path) as z:
        return etree.fromstring(z.read("modelDescription.xml")).get("fmiVersion")


@pytest.mark.parametrize("name", NAMES)
def test_model_description_validates_against_the_fmi_xsd(any_fmus, name):
    version = _fmi_version(any_fmus[name])[0]                          # "2" or "3"
    schema_file = (Path(fmpy.__file__).parent / "schema" / f"fmi{version}" /
                   f"fmi{version}ModelDescription.xsd")
    schema = etree.XMLSchema(etree.parse(str(schema_file)))
    with zipfile.ZipFile(any_fmus[name]) as z:
        doc = etree.fromstring(z.read("modelDescription.xml"))
    assert schema.validate(doc), schema.error_log
    # and the check can fail: an unknown causality is refused
    doc.find(".//ScalarVariable" if version == "2" else ".//Float64").set("causality", "sideways")
    assert not schema.validate(doc)


@pytest.mark.parametrize("name", NAMES)
def test_fmu_manipulation_toolbox_checkers(any_fmus, name):
    ops = pytest.importorskip("fmu_manipulation_toolbox.operations")
    checker = pytest.importorskip("fmu_manipulation_toolbox.checker")
    fmu = ops.FMU(str(any_fmus[name]))
    generic, semantic = checker.OperationGenericCheck(), checker.OperationSemanticCheck()
    fmu.apply_operation(generic)
    fmu.apply_operation(semantic)
    assert generic.compliant_with_version == _fmi_version(any_fmus[name])
    assert semantic.errors == []


@pytest.mark.parametrize("name", NAMES)
def test_units_version_and_tool(any_fmus, name):
    md = read_model_description(str(any_fmus[name]))
    units = {u.name: u for u in md.unitDefinitions}
    for unit in ("rad", "rad/s", "N.m", "J") + (("kg.m2/s",) if name == "IWIPPlant" else ()):
        assert unit in units
    assert units["N.m"].baseUnit.kg == 1 and units["N.m"].baseUnit.m == 2
    assert units["N.m"].baseUnit.s == -2
    assert md.version == "0.1.0"
    assert md.generationTool.startswith("PythonFMU")
    assert md.description and md.author
