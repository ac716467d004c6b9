"""What the runner, the references and the figures read of a closed loop: its part
``"running"``.

:func:`models` reads ``loop.parts["running"]`` (filled where the loops are made,
:mod:`cosim.systems.generated`) into a :class:`Models`.
"""
from dataclasses import dataclass, field

#: The key of this layer's part in ``ClosedLoop.parts``.
KEY = "running"


@dataclass(frozen=True)
class Models:
    """A loop's reference models, its run's end and its presentation.

    Parameters
    ----------
    law, plant, initial_state : callable
        Model functions for the monolithic references: ``law(values)`` the controller
        object, ``plant(values)`` the plant's parameter object, ``initial_state(values)``.
    rhs, integrator : callable
        The plant model's ``rhs(t, x, u, params)`` and integrator class.
    stop_when : tuple or None
        ``(component, output, limit)``: a run ends early once ``|output| > limit``.
    target : dict
        ``{output: value}``: the equilibrium of the recorded coordinates (0 where not given),
        from which the metrics measure them.
    estimate_labels : dict
        ``{regressor code: axis label}`` of the estimate in figures (what theta is, its unit).
    """

    law: object = None
    plant: object = None
    initial_state: object = None
    rhs: object = None
    integrator: object = None
    stop_when: tuple = None
    target: dict = field(default_factory=dict)
    estimate_labels: dict = field(default_factory=dict)


def models(loop):
    """The :class:`Models` of ``loop``."""
    return Models(**loop.parts.get(KEY, {}))


def model(loop, scenario, run, fmus):
    """``(law, plant parameters, initial state)`` of ``run`` for the references."""
    m, values = models(loop), loop.values(scenario, run, fmus)
    return m.law(values), m.plant(values), m.initial_state(values)


def target_state(loop):
    """The equilibrium ``(q*, p = 0)`` in the order of the plant's recorded state."""
    target = models(loop).target
    return tuple(float(target.get(name, 0.0)) for name in loop.record["plant"])
