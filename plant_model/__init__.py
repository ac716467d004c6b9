"""IWIP plant model by hand (thesis 4.1): parameters, port-Hamiltonian dynamics, energy.

The shipped FMUs run the code generated from cosim/systems/iwip.toml; this hand derivation
is the tests' independent reference for it (tests/hand_iwip.py).
"""
from .parameters import IWIPParameters, ParameterError, PHYSICAL_NAMES
from .dynamics import Integrator, energy, rhs, velocities

__all__ = ["IWIPParameters", "ParameterError", "PHYSICAL_NAMES", "Integrator",
           "energy", "rhs", "velocities"]
