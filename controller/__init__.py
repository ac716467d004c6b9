"""IDA-PBC design, control laws, regressors and adaptive laws for the IWIP.

The runtime part (design, regressors, adaptive) is pure Python and runs in the FMU;
:mod:`controller.verify` uses numpy/sympy for design verification only.
"""
from .design import DesignError, Gains, IDAPBCDesign
from .adaptive import AdaptiveIDAPBC
from . import regressors

__all__ = ["DesignError", "Gains", "IDAPBCDesign", "AdaptiveIDAPBC", "regressors"]
