"""Start values from the FMU's own model description, and the FMI type vocabulary of the slaves
and the tools (:mod:`cosim.core.fmi` reads it).

Runs inside the FMUs and imports nothing but the standard library.
"""
import os
from xml.etree import ElementTree

# FMI: a parameter's start value in modelDescription.xml is the value the FMU uses unless the
# importer sets another. pythonfmu and pythonfmu3 slaves take their defaults from Python code,
# so after the variables are registered the slave reads its own modelDescription.xml (the
# parent directory of ``resources``) and takes the start values that differ from the code's
# (an SSP export writes the scenario's values there, for hosts that ignore parameter bindings).

# -- the FMI type vocabulary of the slaves and the tools (cosim.core.fmi reads it) ----------
#: Each FMI 2.0 and FMI 3.0 type name of the variables the FMUs use, as its FMI 2.0 name.
FMI2_TYPE = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean",
             "Float64": "Real", "Int32": "Integer"}
#: The texts of an FMI Boolean start value.
BOOLEAN_TEXT = {"true": True, "1": True, "false": False, "0": False}


def parse_start(typ, text):
    """The start attribute ``text`` of FMI type ``typ`` (any name of :data:`FMI2_TYPE`) as
    its Python value; ValueError if it is not one."""
    text = text.strip()
    typ = FMI2_TYPE[typ]
    if typ == "Real":
        return float(text)                  # xs:double: INF, -INF, NaN parse too
    if typ == "Integer":
        return int(text)
    if text not in BOOLEAN_TEXT:
        raise ValueError(f"{text!r} is not a boolean")
    return BOOLEAN_TEXT[text]


#: Model-description element of each variable kind (FMI 2.0 child of ScalarVariable, FMI 3.0
#: the variable element itself) and the binding's name of that kind.
_START_KINDS = {tag: name.lower() for tag, name in FMI2_TYPE.items()}


def typed_start(kind, text):
    """The start attribute ``text`` as ``kind``'s Python value; ValueError if it is not one."""
    return parse_start(kind.capitalize(), text)


def model_description_path(resources):
    """``<unzipdir>/modelDescription.xml`` for the ``resources`` directory the host gave, or
    None when ``resources`` is not an FMU's resources directory (e.g. at build time, when
    pythonfmu passes the script's own directory)."""
    if not isinstance(resources, str) or not resources:
        return None
    folder = os.path.normpath(resources)
    if os.path.basename(folder) != "resources":
        return None
    return os.path.join(os.path.dirname(folder), "modelDescription.xml")


def read_parameter_starts(path, model_name):
    """``{name: (kind, start text)}`` of the parameters declared in the model description at
    ``path`` (FMI 2.0 or 3.0). Raises (OSError, ElementTree.ParseError, ValueError) when it
    cannot be read or describes another model; the caller catches."""
    root = ElementTree.parse(path).getroot()
    if root.tag != "fmiModelDescription" or root.get("modelName") != model_name:
        raise ValueError(f"it describes model {root.get('modelName')!r}, not {model_name!r}")
    variables = root.find("ModelVariables")
    out = {}
    for var in (variables if variables is not None else ()):
        if var.get("causality") != "parameter":
            continue
        typed = var if var.tag != "ScalarVariable" else next(
            (child for child in var if child.tag in _START_KINDS), None)
        if typed is None or typed.tag not in _START_KINDS:
            raise ValueError(f"parameter {var.get('name')!r} has type "
                             f"{getattr(typed, 'tag', None)!r}")
        if typed.get("start") is not None:
            out[var.get("name")] = (_START_KINDS[typed.tag], typed.get("start"))
    return out
