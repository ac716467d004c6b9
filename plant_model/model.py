"""The plant FMU's model of a design: the parameters and methods that
:mod:`controller.runtime` writes as the plant's Python and C runtimes.

The methods (:mod:`controller.codegen`), over the state ``x = (q..., p...)`` and the inputs:

* ``step``: classical RK4 of the field (:mod:`plant_model.hamiltonian`) over one
  communication step with the inputs held, on substeps no longer than 1 ms and
  ``0.01 / rate`` (``rate`` the description's fastest rate of the plant, of the parameters
  only); a step needing more than ``controller.codegen.MAX_SUBSTEPS`` substeps is refused;
* ``rhs``: the field ``(qdot..., pdot...)``;
* ``outputs``: the sensors' angles, ``qdot``, the true energy ``H`` and the sensors' rates;
* ``conditions``: the leading minors of ``M`` and ``M^-1 + dM`` (which must be > 0; at
  ``q*`` where ``M`` depends on ``q``) and every principal minor of ``R`` (>= 0).
"""
from dataclasses import dataclass

import sympy as sp

from controller import codegen
from controller.values import with_definitions

from .hamiltonian import leading_minors, port_hamiltonian, principal_minors, sensors


@dataclass(frozen=True)
class PlantModel:
    """What the plant's runtimes are written from.

    Attributes
    ----------
    params : list
        The model's parameters in order: the description's physical ones, then ``dM``.
    dM : list
        The inverse-inertia perturbation's symbols (``dM11, dM12, ...``).
    methods : list
        ``step``, ``rhs``, ``outputs``, ``conditions`` (module docstring).
    conditions, dissipation : tuple
        The labels of ``conditions()``'s values: the strict ones (> 0), then those of R
        (>= 0).
    """

    params: list
    dM: list
    methods: list
    conditions: tuple
    dissipation: tuple


def plant_model(d, step_size):
    """The :class:`PlantModel` of design ``d`` (a :class:`controller.symbolic.SymbolicDesign`);
    ``step_size`` is the name of the step's argument."""
    s = d.system
    plant = port_hamiltonian(s, d.Minv, d.inputs, d.varying)
    dM = plant.parameters
    x = list(s.q) + list(s.p)
    rhs = [with_definitions(e, s) for e in list(plant.qdot) + list(plant.pdot)]
    qdot = [with_definitions(e, s) for e in plant.qdot]
    T, _ = sensors(s)
    angles = list(T * sp.Matrix(s.q)) if T is not None else []
    rates = [with_definitions(e, s) for e in T * sp.Matrix(qdot)] if T is not None else []
    strict = [with_definitions(c, s) for c in leading_minors(s.M)
              + leading_minors(d.Minv + plant.dM)]
    labels = ([f"M leading minor {k}" for k in range(1, s.n + 1)]
              + [f"M^-1 + dM leading minor {k}" for k in range(1, s.n + 1)])
    if d.varying:                 # M(q): the minors at q* (the designer checks the region)
        at = dict(zip(s.q, s.equilibrium))
        strict = [c.subs(at) for c in strict]
        labels = [f"{label} at q*" for label in labels]
    R_minors = principal_minors(s.R)
    R = [with_definitions(c, s) for c, _ in R_minors]
    rate = with_definitions(s.rate, s) if s.rate is not None else None
    methods = [codegen.rk4_step_method(s.t, x, list(plant.inputs), rhs, rate=rate,
                                       state_arg="x", step_size=step_size),
               codegen.method("rhs", [s.t] + x + list(plant.inputs), rhs,
                              doc="(qdot..., pdot...)"),
               codegen.method("outputs", x,
                              angles + qdot + [with_definitions(plant.H, s)] + rates,
                              doc="(measured angles..., qdot..., H, measured rates...)"),
               codegen.method("conditions", (), strict + R,
                              doc="leading minors of M and M^-1 + dM (> 0), principal "
                              "minors of R (>= 0)")]
    return PlantModel([q.symbol for q in s.parameters.values()] + dM, dM, methods,
                      tuple(labels), tuple(label for _, label in R_minors))
