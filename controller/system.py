"""A mechanical system of the designer's class, read from a description file (TOML).

The class (thesis chapter 2, docs/design.md section 10): ``n`` degrees of freedom with a
constant inertia matrix ``M``, ``m = n - 1`` inputs through a constant ``G`` (underactuation
degree one), potential ``V(q)``, dissipation ``R``; or, for ``n = 2``, ``M``, ``Md`` and ``G``
depending on one coordinate ``q_r``, with an operating region (``[design]
region``) over which the designer checks ``Md(q) > 0``. A description gives the coordinates, the
physical parameters (value, unit, description), named derived quantities, ``M``, ``V``,
``G``, ``R``, an input disturbance and a potential perturbation, the target equilibrium, the
design's free choices (``Md``, the free part ``Phi(z)`` of ``Vd``, ``Kv``, gains and derived
design quantities) and the uncertainty cases for the adaptive law. See
``cosim/systems/iwip.toml`` for a complete one.

Expressions are parsed by sympy from text with a fixed vocabulary: the description's own
names, ``t``, ``z`` (``z1, z2, ...`` for n > 2) and the functions in :data:`FUNCTIONS`.
Design-time only (sympy): the FMUs run code generated from it.

This module reads a description (:func:`load`, :func:`from_dict`); what it holds is
:mod:`controller.description`'s, its values are parsed by :mod:`controller.reader` and its
tables read by :mod:`controller.sections`.
"""
from pathlib import Path
import tomllib

try:                                   # sympy: the extra [design]; without it this module
    import sympy as sp                 # still gives DescriptionError and a clear message
except ImportError:
    sp = None

from . import sections
from .description import (COORDINATE_UNITS, INTEGRALS, KINDS, RULES, Kinetic, Measured,
                          Quantity, SystemDescription, Target, Uncertainty)
from .errors import DescriptionError
from .reader import FUNCTIONS, TOP, Reader

__all__ = ["load", "from_dict", "SystemDescription", "Quantity", "Measured", "Uncertainty",
           "Target", "Kinetic", "FUNCTIONS", "KINDS", "INTEGRALS", "RULES", "COORDINATE_UNITS",
           "DescriptionError"]


def load(path):
    """Read a system description (TOML) into a :class:`SystemDescription`."""
    if sp is None:
        raise DescriptionError(f"{path}: reading a system description needs sympy: "
                               'pip install -e ".[design]"')
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError):
        raise DescriptionError(f"system description not found: {path}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DescriptionError(f"cannot read system description {path}: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise DescriptionError(f"malformed system description {path}: {err}") from None
    return from_dict(data, path)


def from_dict(data, path="<system>"):
    """Build a :class:`SystemDescription` from parsed TOML data, checking its structure
    (the tables in the order of a description: the error is that of the first one)."""
    r = Reader(path, data)
    unknown = set(data) - TOP
    if unknown:
        r.fail(f"unknown key(s) {', '.join(sorted(unknown))}")
    system_name = data.get("name", Path(path).stem)
    if not (isinstance(system_name, str) and system_name.isidentifier()):
        r.fail(f"name {system_name!r} must be an identifier (letters, digits, _): it names the "
               "FMUs and the generated modules")
    coordinates = sections.coordinates(r, data)
    q = coordinates["q"]
    fmus = sections.fmu_names(r, data)
    measured = sections.measured(r, r.table(data, "measured", required=False), q)
    params = r.quantities(r.table(data, "parameters"), "parameters")
    derived = r.derived(r.table(data, "derived", required=False), "derived")
    model = sections.model(r, data, len(q))
    at = {**{x.symbol: x.value for x in params.values()},
          **dict(zip(q, coordinates["equilibrium"]))}
    for sym, expr in derived.items():
        at[sym] = expr.subs(at)
    design = sections.design(r, data, len(q), model["G"].shape[1], q,
                             (model["M"], model["G"], at))
    return SystemDescription(
        name=system_name, title=str(data.get("title", "")),
        source=str(data.get("source", "")), path=str(path), **coordinates,
        parameters=params, derived=derived, **model, **design,
        uncertainty=sections.uncertainties(r, data, params, model["t"]), fmu_names=fmus,
        measured=measured)
