"""The plant FMU's parts (:class:`~controller.runtime.parts.Parts`): its model, written
from the design by :func:`plant_model.model.plant_model`, and its variable tables (the
contract's rows). Design time only.
"""
from plant_model.model import plant_model

from fmu_src.contract import PLANT, named
from fmu_src.contract import text as row_text

from .parts import STEP, Parts, command, fmu_unit, input_unit, model_names, origin, rules


def plant_parts(d):
    """The :class:`Parts` of the plant of design ``d``: its model
    (:func:`plant_model.model.plant_model`) and the variable tables."""
    s = d.system
    name = model_names(s)[0]
    model = plant_model(d, STEP)
    dM = model.dM
    info = [(q.name, q.value, fmu_unit(q.unit, f"[parameters] {q.name}"), q.description)
            for q in s.parameters.values()]
    pairs = [(i, j) for i in range(s.n) for j in range(i, s.n)]       # the order of dM
    info += [(sym.name, 0.0, _inverse_inertia_unit(s, i, j),
              row_text(named(PLANT, "dM{i}{j}"), name=sym.name))
             for sym, (i, j) in zip(dM, pairs)]
    state, outputs = _plant_outputs(s)
    tables = {"NAME": name, "TITLE": s.title, "PARAMETERS": info, "STATE": state,
              "INITIAL": tuple(s.initial), "EQUILIBRIUM": tuple(s.equilibrium),
              "RULES": rules(s.parameters.values()),
              "INPUTS": [(n, input_unit(s, j), row_text(named(PLANT, "{u}"), u=n))
                         for j, n in enumerate(s.inputs)],
              "OUTPUTS": outputs,
              "CONDITIONS": model.conditions,
              "DISSIPATION": model.dissipation}
    return Parts(name, model.params, model.methods, f"{s.title or s.name}: plant (generated).",
                 origin(s), f"`{command(s)}`", tables)


def _plant_outputs(s):
    """``(state, outputs)`` of the plant, ``[(name, unit, description)]`` each (the
    contract's rows): the state (q, p), then the measured angles, the velocities, H and the
    measured rates."""
    def row(name, **fields):
        v = named(PLANT, name)
        return v.name.format(**fields), row_text(v, **fields)

    coordinates = [row("{q}", q=q.name, text=s.coordinate_text.get(q.name,
                                                                f"coordinate {q.name}"))
                   for q in s.q]
    momenta = [row("{p}", p=p.name) for p in s.p]
    state = ([(n, s.unit(i)[0], t) for i, (n, t) in enumerate(coordinates)]
             + [(n, s.unit(i)[2], t) for i, (n, t) in enumerate(momenta)])
    measured = [row("{m}", m=m.name, text=m.description or f"measured {m.name}")
                for m in s.measured]
    velocities = [row("d{q}", q=q.name) for q in s.q]
    rates = [row("d{m}", m=m.name) for m in s.measured]
    outputs = (state + [(n, named(PLANT, "{m}").unit, t) for n, t in measured]
               + [(n, s.unit(i)[1], t) for i, (n, t) in enumerate(velocities)]
               + [("H", named(PLANT, "H").unit, named(PLANT, "H").description)]
               + [(n, named(PLANT, "d{m}").unit, t) for n, t in rates])
    return state, outputs


def _inverse_inertia_unit(s, i, j):
    """The unit of the inverse-inertia perturbation ``dM[i, j]``: that of (M^-1)_ij, 1/kg
    times 1/m for each of i, j that is an angle (1/(kg.m2) for two angles, 1/kg for two
    lengths)."""
    angles = sum(s.unit(k)[0] == "rad" for k in (i, j))
    return {0: "1/kg", 1: "1/(kg.m)", 2: "1/(kg.m2)"}[angles]
