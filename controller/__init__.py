"""IDA-PBC for the IWIP by hand (thesis 4.2-4.5), and the symbolic designer and generators.

``design``, ``regressors``, ``adaptive`` and ``verify`` are the hand derivation: the tests'
independent reference for the code that ``symbolic``, ``codegen``, ``ccodegen`` and
``runtime`` generate from a system description (the shipped FMUs run that generated code).
"""
from .design import DesignError, Gains, IDAPBCDesign
from .adaptive import AdaptiveIDAPBC
from . import regressors

__all__ = ["DesignError", "Gains", "IDAPBCDesign", "AdaptiveIDAPBC", "regressors"]
