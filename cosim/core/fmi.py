"""The FMI type vocabulary of the tools: type names, start values as text and as Python values.

The FMUs and the tools share one table (``fmu_src.fmu_starts``, which runs inside the FMUs
and needs the standard library only); this module adds what only the tools need. Types are
named as in FMI 2.0 (``"Real"``, ``"Integer"``, ``"Boolean"``); FMI 3.0's ``Float64`` and
``Int32`` map to them.
"""
import math
import os

from fmpy import read_model_description

from fmu_src.fmu_starts import BOOLEAN_TEXT, FMI2_TYPE, parse_start

__all__ = ["BOOLEAN_TEXT", "FMI2_TYPE", "KIND", "PYTHON_TYPE", "file_version",
           "model_description", "parse_start", "start_text", "typed_start", "value_type"]

_DESCRIPTIONS = {}


def file_version(path):
    """``(absolute path, modification time [ns])`` of a file: the key of what is read from
    it once per process."""
    path = os.path.abspath(path)
    return path, os.stat(path).st_mtime_ns


def model_description(path):
    """fmpy's model description of an FMU file, read once per file version in a process:
    the one cache of them (the master's loading, the closed loop's interface, the external
    engines, the figures' units and the tests' FMU helper share it)."""
    key = file_version(path)
    if key not in _DESCRIPTIONS:
        _DESCRIPTIONS[key] = read_model_description(key[0])
    return _DESCRIPTIONS[key]

#: The Python type of each FMI 2.0 type name.
PYTHON_TYPE = {"Real": float, "Integer": int, "Boolean": bool}
#: What a value of each type must be, for error messages.
KIND = {"Real": "a number", "Integer": "an integer", "Boolean": "true or false"}


def value_type(variable):
    """``"Real"``, ``"Integer"`` or ``"Boolean"`` of an fmpy model variable (FMI 2.0 or 3.0)."""
    return FMI2_TYPE.get(variable.type, variable.type)


def typed_start(variable):
    """The start value of an fmpy model variable as its Python value (None if it has none).

    fmpy gives FMI 2.0 start values as text and FMI 3.0 ones as text or numbers; an
    Integer's start is read through ``float`` so that ``"3.0"`` reads as 3."""
    start = variable.start
    if start is None:
        return None
    typ = value_type(variable)
    if typ == "Boolean":
        return start if isinstance(start, bool) else BOOLEAN_TEXT.get(str(start).strip(), False)
    return int(float(start)) if typ == "Integer" else float(start)


def start_text(typ, value):
    """``value`` as the text of an FMI ``start`` attribute of type ``typ``: ``true``/``false``,
    an integer, or the shortest round-trip decimal of a Real (xs:double's ``INF``, ``-INF``,
    ``NaN`` if it is not finite)."""
    typ = FMI2_TYPE[typ]
    if typ == "Boolean":
        return "true" if value else "false"
    if typ == "Integer":
        return str(int(value))
    value = float(value)
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "INF" if value > 0 else "-INF"
    return repr(value)
