"""The IDA-PBC designer: a system description in, a design and its generated runtime out.

- :mod:`~controller.system`: read a description (TOML) into a ``SystemDescription``
  (:mod:`~controller.description`; ``load``, exported here), with
  :mod:`~controller.reader` and :mod:`~controller.sections`;
- :mod:`~controller.symbolic`: derive the design with sympy, a ``SymbolicDesign``
  (:mod:`~controller.symbolic_design`), and check its conditions (``design``, exported
  here); its parts :mod:`~controller.constant`, :mod:`~controller.varying`,
  :mod:`~controller.calculus`, :mod:`~controller.values`, and the inertia-estimating law's
  design :mod:`~controller.estimation`;
- :mod:`~controller.codegen`: the code generator: the program shared by both printers, the
  Python printer and the C printer;
- :mod:`~controller.runtime`: the FMUs' runtime modules (Python and C) of a design;
- :mod:`~controller.errors`: ``DescriptionError``, ``DesignFailure``, ``CodegenError``;
- :mod:`~controller.reference`: the IWIP's design by hand (thesis 4.2-4.5), the tests'
  independent reference, not used at run time.

    from controller import load, design
    d = design(load("cosim/systems/iwip.toml"))
    d.check()
"""
import importlib

from .errors import CodegenError, DescriptionError, DesignFailure

# The designer needs sympy (the extra [design]), which is slow to import, while running the
# shipped FMUs needs neither the designer nor sympy. So the submodules and the names taken
# from them are imported on first use (module __getattr__, PEP 562): `import controller`
# stays cheap, works without sympy, and imports no sympy until the designer is used.
_SUBMODULES = ("system", "symbolic", "codegen", "runtime", "reference")
_FROM = {"load": "system", "SystemDescription": "system",
         "design": "symbolic", "SymbolicDesign": "symbolic"}

__all__ = ["load", "design", "SystemDescription", "SymbolicDesign", "DescriptionError",
           "DesignFailure", "CodegenError", *_SUBMODULES]


def __getattr__(name):
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    if name in _FROM:
        return getattr(importlib.import_module(f"{__name__}.{_FROM[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
