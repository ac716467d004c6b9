"""IWIP plant model: parameters, port-Hamiltonian dynamics, energy (pure Python)."""
from .parameters import IWIPParameters, ParameterError, PHYSICAL_NAMES
from .dynamics import Integrator, energy, from_physical, rhs, step, velocities

__all__ = ["IWIPParameters", "ParameterError", "PHYSICAL_NAMES", "Integrator",
           "energy", "from_physical", "rhs", "step", "velocities"]
