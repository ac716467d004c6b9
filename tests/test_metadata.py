"""FMU metadata for other tools: FMI XSD (fmpy's schemas), a second checker
(fmu-manipulation-toolbox), unit definitions, version and generation tool."""
from pathlib import Path
import zipfile

import fmpy
import pytest
from fmpy import read_model_description
from lxml import etree

NAMES = ["IWIPPlant", "AdaptiveIDAPBC"]


@pytest.mark.parametrize("name", NAMES)
def test_model_description_validates_against_the_fmi2_xsd(fmus, name):
    schema_file = Path(fmpy.__file__).parent / "schema" / "fmi2" / "fmi2ModelDescription.xsd"
    schema = etree.XMLSchema(etree.parse(str(schema_file)))
    with zipfile.ZipFile(fmus[name]) as z:
        doc = etree.fromstring(z.read("modelDescription.xml"))
    assert schema.validate(doc), schema.error_log
    # and the check can fail: an unknown causality is refused
    doc.find(".//ScalarVariable").set("causality", "sideways")
    assert not schema.validate(doc)


@pytest.mark.parametrize("name", NAMES)
def test_fmu_manipulation_toolbox_checkers(fmus, name):
    ops = pytest.importorskip("fmu_manipulation_toolbox.operations")
    checker = pytest.importorskip("fmu_manipulation_toolbox.checker")
    fmu = ops.FMU(str(fmus[name]))
    generic, semantic = checker.OperationGenericCheck(), checker.OperationSemanticCheck()
    fmu.apply_operation(generic)
    fmu.apply_operation(semantic)
    assert generic.compliant_with_version == "2.0"
    assert semantic.errors == []


@pytest.mark.parametrize("name", NAMES)
def test_units_version_and_tool(fmus, name):
    md = read_model_description(str(fmus[name]))
    units = {u.name: u for u in md.unitDefinitions}
    for unit in ("rad", "rad/s", "N.m", "J") + (("kg.m2/s",) if name == "IWIPPlant" else ()):
        assert unit in units
    assert units["N.m"].baseUnit.kg == 1 and units["N.m"].baseUnit.m == 2
    assert units["N.m"].baseUnit.s == -2
    assert md.version == "0.1.0"
    assert md.generationTool.startswith("PythonFMU")
    assert md.description and md.author
