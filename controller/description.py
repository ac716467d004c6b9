"""What a system description holds (:class:`SystemDescription`, read by
:mod:`controller.system`): its quantities, measured coordinates, uncertainty cases, target
poles and kinetic entry, and the words a description may use for them (:data:`KINDS`,
:data:`INTEGRALS`, :data:`RULES`, :data:`COORDINATE_UNITS`). The fields are sympy objects;
this module imports without sympy."""
from __future__ import annotations

from dataclasses import dataclass, field

try:                                   # sympy: the extra [design]; without it this module
    import sympy as sp                 # still imports (the loader says what is missing)
except ImportError:
    sp = None

#: The kinds of an uncertainty case (``[[uncertainty]] kind``).
KINDS = ("input", "friction", "inertia", "potential")
#: How the designer integrates along the characteristics: in closed form by sympy where it
#: can (else numerically over the region), or numerically only.
INTEGRALS = ("closed form", "numerical")
#: Rules a parameter's value may carry (``rule = "> 0"``), checked by the FMUs.
RULES = ("> 0", ">= 0")
#: Units a coordinate may be declared in (``[coordinates] units``, default "rad"), with the
#: units of its velocity and of its momentum ``p = M qdot`` that the FMUs declare: an angle's
#: momentum is an angular momentum (kg.m2/s), a length's a linear one (kg.m/s).
COORDINATE_UNITS = {"rad": ("rad/s", "kg.m2/s"), "m": ("m/s", "kg.m/s")}


@dataclass(frozen=True)
class Quantity:
    """A named parameter or gain: ``symbol``, default ``value``, ``unit``, ``description``."""

    name: str
    symbol: sp.Symbol
    value: float
    unit: str = "1"
    description: str = ""
    rule: str = ""                  # "", "> 0" or ">= 0"


@dataclass(frozen=True)
class Measured:
    """A sensor coordinate ``name = T q`` (constant T): the plant outputs it and its rate
    ``d<name>``, the controller may take them instead of (q, p) (``input_coordinates = 1``)."""

    name: str
    q: sp.Expr                      # linear in q, constant coefficients
    description: str = ""


@dataclass(frozen=True)
class Uncertainty:
    """An uncertainty case of the adaptive law; its regressor code ``phi`` is its position
    in the description, from 1."""

    kind: str
    theta: str
    phi: int
    regressor: object = None        # sympy expression in t (kind "input")
    description: str = ""


@dataclass(frozen=True)
class Target:
    """``[design.target]``: the closed-loop poles [1/s] of the loop ``u = u_ida`` linearised
    at ``(q*, 0)`` (``2n``, closed under conjugation) and the gains the designer solves for
    them (:mod:`controller.tuning`); the gains' values in the description are the start."""

    poles: tuple                    # complex
    free: tuple                     # names of [design.gains]


@dataclass(frozen=True)
class Kinetic:
    """``[design.kinetic]``: the entry of ``Md`` (a name written in ``[design] Md``) that the
    designer finds from the kinetic matching ODE as a function of ``q_r``, and its value at
    ``q*`` (an expression of the parameters and gains)."""

    unknown: object                 # sympy Symbol
    at: object                      # sympy expression


@dataclass
class SystemDescription:
    """A parsed description: sympy objects and the metadata of every quantity."""

    name: str
    title: str
    source: str
    path: str
    q: tuple
    p: tuple
    coordinate_text: dict
    equilibrium: tuple
    parameters: dict                 # name -> Quantity (physical, the plant's)
    derived: dict                    # symbol -> expression (in order)
    M: sp.Matrix
    V: sp.Expr
    G: sp.Matrix
    R: sp.Matrix
    inputs: tuple
    disturbance: sp.Matrix
    dV: sp.Expr
    rate: object                     # fastest rate of the plant [1/s] (expression) or None
    gains: dict                      # name -> Quantity
    design_derived: dict             # symbol -> expression (in order)
    Md: sp.Matrix
    Phi: sp.Expr
    z: tuple                         # symbols of the free coordinates in Phi
    Kv: sp.Matrix
    uncertainty: tuple = ()
    region: dict = field(default_factory=dict)   # coordinate symbol -> (low, high)
    t: object = field(default_factory=lambda: sp.Symbol("t", real=True))
    initial: tuple = ()              # start values of (q..., p...) of the plant FMU
    fmu_names: dict = field(default_factory=dict)   # {"plant": ..., "controller": ...}
    measured: tuple = ()             # Measured, empty or one per coordinate
    units: tuple = ()                # unit of each coordinate (COORDINATE_UNITS), "rad" if empty
    momentum_units: tuple = ()       # unit of each momentum, COORDINATE_UNITS' if empty
    input_units: tuple = ()          # unit of each input, the generalised force's if empty
    target: Target = None            # [design.target], or None
    kinetic: Kinetic = None          # [design.kinetic], or None
    integrals: str = "closed form"   # [design] integrals: "closed form" first, or "numerical"

    @property
    def n(self):
        return len(self.q)

    def unit(self, i):
        """``(q unit, velocity unit, momentum unit)`` of coordinate ``i`` (from 0): the
        momentum's as declared (``[coordinates] momentum_units``), else that of ``p = M
        qdot`` with M in kg or kg.m2 (:data:`COORDINATE_UNITS`)."""
        q_unit = self.units[i] if self.units else "rad"
        velocity, momentum = COORDINATE_UNITS[q_unit]
        return (q_unit, velocity, self.momentum_units[i] if self.momentum_units else momentum)
