"""The description reader's parts: :class:`Reader` (the names a description defines, its
expressions parsed by sympy from text with a fixed vocabulary, matrices, quantities, each
refused naming the file and the key) and the keys each table may have. Design time
(sympy); without sympy the module imports and :data:`FUNCTIONS` is empty."""
import math

from fmu_src.adaptive_law import INPUT_COORDINATES, U
from fmu_src.adaptive_law import OUTPUTS as CONTROLLER_OUTPUTS
from fmu_src.adaptive_law import PARAMETERS as CONTROLLER_PARAMETERS
from fmu_src.fmu_common import base_units

try:                                   # sympy: the extra [design]; without it this module
    import sympy as sp                 # still imports (the loader says what is missing)
    from sympy.parsing.sympy_parser import parse_expr
except ImportError:
    sp = None

from .description import RULES, Quantity
from .errors import DescriptionError

_FUNCTION_NAMES = ("sin", "cos", "tan", "exp", "log", "sqrt", "atan", "atan2", "sinh", "cosh",
                   "tanh", "Abs", "Max", "Min", "pi")
#: Functions and constants an expression may use.
FUNCTIONS = {name: getattr(sp, name) for name in _FUNCTION_NAMES} if sp else {}
#: Names the generated runtime uses itself (time, free coordinate, step size, state, ...).
_RESERVED = ({"t", "z", "x", "step_size", "self", "math", "tau", "lambda_k",
              # the generated FMUs' slave attributes
              "H", "time", "error", "inputs", "initialized"}
             # the controller FMU's own variables (its fixed interface), but its output u,
             # which a plant's input may share the name of (the connection is by name)
             | {name for name, *_ in CONTROLLER_OUTPUTS[U + 1:] + CONTROLLER_PARAMETERS}
             | {INPUT_COORDINATES})
_PARSER_GLOBALS = ({"Integer": sp.Integer, "Float": sp.Float, "Rational": sp.Rational,
                    "Symbol": sp.Symbol, **FUNCTIONS} if sp else {})
#: The top-level keys of a description, and the keys of each of its tables.
TOP = {"name", "title", "source", "coordinates", "parameters", "derived", "model", "design",
       "uncertainty", "fmus", "measured"}
KEYS = {"model": {"M", "V", "G", "R", "inputs", "input_units", "disturbance", "dV", "rate"},
        "design": {"Md", "Phi", "Kv", "gains", "derived", "region", "target", "kinetic",
                   "integrals"},
        "target": {"poles", "free"},
        "kinetic": {"solve", "at"},
        "uncertainty": {"kind", "theta", "regressor", "description"},
        "quantity": {"value", "unit", "description", "rule"},
        "fmus": {"plant", "controller"},
        "measured": {"q", "description"}}


class Reader:
    """The names a description defines while it is read, and its values parsed and checked,
    each refusal naming the file (:meth:`fail`)."""

    def __init__(self, path, data):
        self.path, self.data = str(path), data
        self.names = {}

    def fail(self, message):
        raise DescriptionError(f"{self.path}: {message}")

    def keys(self, table, allowed, where):
        unknown = set(table) - set(allowed)
        if unknown:
            self.fail(f"unknown key(s) {', '.join(sorted(unknown))} in {where} (known: "
                      f"{', '.join(sorted(allowed))})")

    def table(self, data, key, required=True):
        value = data.get(key)
        if value is None:
            if required:
                self.fail(f"missing [{key}]")
            return {}
        if not isinstance(value, dict):
            self.fail(f"{key} must be a table")
        return value

    def required_table(self, table, where, required, kind, form):
        """``table`` (None when absent) checked as a table of the keys ``KEYS[kind]``
        with every key of ``required`` (in that order), written like ``form``."""
        if table is None:
            return None
        if not isinstance(table, dict):
            self.fail(f"{where} must be a table {form}")
        self.keys(table, KEYS[kind], where)
        for key in required:
            if key not in table:
                self.fail(f"{where} needs {key}")
        return table

    def symbol(self, name, where):
        if not isinstance(name, str) or not name.isidentifier():
            self.fail(f"{where}: {name!r} is not a name")
        if name in self.names or name in FUNCTIONS or name in _RESERVED \
                or (name[0] == "z" and name[1:].isdigit()):
            self.fail(f"{where}: name {name!r} is used twice or reserved")
        self.names[name] = sp.Symbol(name, real=True)
        return self.names[name]

    def finite(self, value, where):
        """Refuse a NaN or an infinity (TOML's ``nan``, ``inf``): the generated code would
        hold a bare ``nan``."""
        if not math.isfinite(value):
            self.fail(f"{where} = {value!r} must be a finite number")

    def expr(self, text, where, extra=None):
        if isinstance(text, (int, float)) and not isinstance(text, bool):
            self.finite(text, where)
            return sp.Float(text) if isinstance(text, float) else sp.Integer(text)
        if not isinstance(text, str):
            self.fail(f"{where}: {text!r} must be an expression (text) or a number")
        local = {k: v for k, v in self.names.items() if v is not None}
        local.update(extra or {})
        try:
            value = parse_expr(text, local_dict=local, global_dict=dict(_PARSER_GLOBALS))
        except Exception as err:
            self.fail(f"{where}: cannot parse {text!r} ({type(err).__name__}: {err})")
        unknown = {s.name for s in getattr(value, "free_symbols", ())} - set(local)
        if unknown:
            self.fail(f"{where}: {text!r} names unknown {', '.join(sorted(unknown))}")
        return value

    def matrix(self, rows, where, shape=None, extra=None):
        if not (isinstance(rows, list) and rows and all(isinstance(r, list) for r in rows)
                and len({len(r) for r in rows}) == 1):
            self.fail(f"{where} must be a list of equally long rows")
        out = sp.Matrix([[self.expr(x, f"{where}[{i}][{j}]", extra) for j, x in enumerate(r)]
                         for i, r in enumerate(rows)])
        if shape is not None and out.shape != shape:
            self.fail(f"{where} must be {shape[0]} x {shape[1]}, not "
                      f"{out.shape[0]} x {out.shape[1]}")
        return out

    def quantities(self, table, where):
        out = {}
        for name, spec in table.items():
            if not isinstance(spec, dict) or "value" not in spec:
                self.fail(f"[{where}] {name} needs {{ value = ..., unit = ... }}")
            self.keys(spec, KEYS["quantity"], f"[{where}] {name}")
            value = spec["value"]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                self.fail(f"[{where}] {name}: value {value!r} must be a number")
            self.finite(value, f"[{where}] {name}")
            rule = spec.get("rule", "")
            if rule not in ("",) + RULES:
                self.fail(f"[{where}] {name}: rule {rule!r} must be one of "
                          f"{', '.join(repr(x) for x in RULES)}")
            unit = spec.get("unit", "1")
            if not isinstance(unit, str):
                self.fail(f"[{where}] {name}: unit {unit!r} must be a string")
            if unit:
                self.check_unit(unit, f"[{where}] {name}")
            out[name] = Quantity(name, self.symbol(name, f"[{where}]"), float(value), unit,
                                 str(spec.get("description", "")), rule)
        return out

    def units(self, values, count, where):
        """``values`` as ``count`` units the FMUs can declare (:func:`base_units`), or ()
        when not given."""
        if values is None:
            return ()
        if not (isinstance(values, list) and len(values) == count
                and all(isinstance(x, str) for x in values)):
            self.fail(f"{where} must be {count} units, one per entry")
        for value in values:
            self.check_unit(value, where)
        return tuple(values)

    def check_unit(self, unit, where):
        """Refuse ``unit``, naming ``where``, unless the FMUs can declare it (the check their
        unit definitions make, :func:`base_units`)."""
        try:
            base_units(unit)
        except ValueError as err:
            self.fail(f"{where}: {err}")

    def derived(self, table, where):
        out = {}
        for name, text in table.items():
            value = self.expr(text, f"[{where}] {name}")
            out[self.symbol(name, f"[{where}]")] = value
        return out
