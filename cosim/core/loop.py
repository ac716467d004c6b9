"""The closed loop as data: what the master, the engines, the SSP export, the sweeps, the
references and the report all consume.

A :class:`ClosedLoop` holds the components and the FMU each instantiates, the connections,
the signals to record, the runs a scenario is simulated with (``standard``, ``adaptive``),
how a scenario's ``[uncertainty]`` values become component parameters and which parameter
the adaptive law estimates. What only a layer above reads (the build inputs, the reference
models, the labels) is in the loop's ``parts``, keyed by that layer, which reads it into its
own dataclass (:mod:`cosim.fmus.parts`, :mod:`cosim.running.parts`,
:mod:`cosim.studies.parts`).

Parameter names, types and defaults are not listed here: they are read from the FMUs' own
model descriptions (:meth:`ClosedLoop.interface`), so an FMU parameter is a scenario
parameter as soon as the FMU has it. A loop never builds FMUs: the methods that need the
interface take the FMUs (``{model: path}``), which the caller builds or finds
(:func:`cosim.fmus.build.ensure_fmus`). The loops themselves are made in
:mod:`cosim.systems`.
"""
from dataclasses import dataclass, field, replace

from cosim.core import fmi


class LoopError(ValueError):
    """A parameter or closed loop that does not exist; the message names the culprit."""


#: The runs :class:`ClosedLoop` and :class:`Shape` derive ``"rates"`` from.
STANDARD, ESTIMATING, RATES = "standard", "estimating", "rates"


@dataclass(frozen=True)
class Shape:
    """What a scenario file may name of a closed loop: its components, runs and
    uncertainty names (cheap: a described system's shape is read without designing it)."""

    components: tuple
    runs: tuple
    uncertainty: tuple

    def __post_init__(self):
        # the run "rates" of a loop with "estimating", as ClosedLoop derives it
        if ESTIMATING in self.runs and STANDARD in self.runs and RATES not in self.runs:
            object.__setattr__(self, "runs", tuple(self.runs) + (RATES,))


@dataclass(frozen=True)
class Variable:
    """A parameter or input of an FMU as its model description declares it.

    ``type`` is ``"Real"``, ``"Integer"`` or ``"Boolean"`` (FMI 3.0's Float64 and Int32 are
    named as in FMI 2.0); ``start`` is the typed start value (None if the FMU gives none).
    """

    name: str
    type: str
    causality: str
    start: object
    unit: str = ""
    description: str = ""

    def cast(self, value, where):
        """``value`` as this variable's Python type; :class:`LoopError` naming ``where``."""
        if self.type == "Boolean":
            if isinstance(value, bool) or value in (0, 1):
                return bool(value)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            if self.type == "Real":
                return float(value)
            if float(value).is_integer():
                return int(value)
        raise LoopError(f"{where} = {value!r} must be {fmi.KIND[self.type]}")


def read_interface(path):
    """``{name: Variable}`` of the parameters and inputs of an FMU file (from its model
    description, read once per file version: :func:`cosim.core.fmi.model_description`)."""
    return {v.name: Variable(v.name, fmi.value_type(v), v.causality, fmi.typed_start(v),
                             v.unit or "", v.description or "")
            for v in fmi.model_description(path).modelVariables
            if v.causality in ("parameter", "input")}


@dataclass(frozen=True)
class ClosedLoop:
    """One closed loop of FMUs: its wiring, runs and scenario mapping, as data.

    Parameters
    ----------
    name : str
        Registry name (``"iwip"``); a scenario's ``system`` key names it.
    system : str
        Name of the connected system (the SSP ``System``).
    components : dict
        ``{component: model}``, e.g. ``{"plant": "IWIPPlant", ...}``, in stepping order.
    connections : tuple of (str, str)
        ``("plant.q1", "controller.q1")`` pairs in Gauss-Seidel resolution order.
    record : dict
        ``{component: (output, ...)}``: the signals engines sample and CSVs list first.
    runs : dict
        ``{run: {component: {parameter: value}}}`` set on top of the scenario per run; with
        ``estimating`` and ``standard`` also ``rates``, the standard run with
        ``input_coordinates = 1``.
    unused : dict
        ``{run: {"component.parameter", ...}}`` that do not change that run (sweeps share it).
    uncertainty : dict
        ``{name: derive}``; ``derive(value, values)`` returns ``{component: {parameter:
        value}}`` from a scenario's ``[uncertainty] name = value``, ``values`` being every
        component's complete parameter values.
    estimate : tuple or None
        ``(component.selector, {code: "component.parameter" or "uncertainty.name"})``: the
        true value of what the adaptive law estimates, by the selector's value.
    parts : dict
        ``{layer key: {field: value}}``: what a layer above reads of the loop, opaque here
        (the build inputs :mod:`cosim.fmus.parts`, the reference models and presentation
        :mod:`cosim.running.parts`, the analysis :mod:`cosim.studies.parts`).
    """

    name: str
    system: str
    components: dict
    connections: tuple
    record: dict
    runs: dict = field(default_factory=lambda: {"default": {}})
    unused: dict = field(default_factory=dict)
    uncertainty: dict = field(default_factory=dict)
    estimate: tuple = None
    parts: dict = field(default_factory=dict)

    def __post_init__(self):
        # a loop that offers "estimating" (the laws fed the measured angles and rates) also
        # offers "rates": the standard law fed the same measurements, its momentum rebuilt
        # with the nominal inertia (input_coordinates = 1)
        if ESTIMATING in self.runs and RATES not in self.runs and STANDARD in self.runs:
            run = {comp: dict(values) for comp, values in self.runs[STANDARD].items()}
            run.setdefault("controller", {})["input_coordinates"] = 1
            object.__setattr__(self, "runs", {**self.runs, RATES: run})
            if STANDARD in self.unused:
                object.__setattr__(self, "unused", {**self.unused,
                                                    RATES: self.unused[STANDARD]})

    def with_part(self, key, **values):
        """This loop with ``values`` added to or replacing the fields of its part ``key``."""
        return replace(self, parts={**self.parts, key: {**self.parts.get(key, {}), **values}})

    # -- FMUs ------------------------------------------------------------------------------
    def component_fmus(self, fmus):
        """``{component: FMU path}`` from ``{model: FMU path}``."""
        return {comp: fmus[model] for comp, model in self.components.items()}

    def interface(self, fmus):
        """``{component: {name: Variable}}``: parameters and inputs from the model
        descriptions of ``fmus`` (``{model: path}``)."""
        if fmus is None:
            raise LoopError(f"closed loop {self.name!r}: its interface is read from its "
                            "FMUs; give them (cosim.fmus.build.ensure_fmus builds them)")
        return {comp: read_interface(fmus[model]) for comp, model in self.components.items()}

    # -- scenario -> parameters ------------------------------------------------------------
    def check_name(self, key, fmus, where=""):
        """Raise :class:`LoopError` unless ``"component.parameter"`` or ``"uncertainty.name"``
        is something a scenario can set."""
        table, _, name = key.partition(".")
        if table == "uncertainty" and name in self.uncertainty:
            return key
        iface = self.interface(fmus)
        if table in iface and iface[table].get(name) is not None \
                and iface[table][name].causality == "parameter":
            return key
        prefix = f"{where}: " if where else ""
        if table in iface or table == "uncertainty":
            known = (sorted(self.uncertainty) if table == "uncertainty" else
                     sorted(n for n, v in iface[table].items() if v.causality == "parameter"))
            raise LoopError(f"{prefix}unknown [{table}] parameter {name!r} "
                            f"(known: {', '.join(known) or 'none'})")
        raise LoopError(f"{prefix}unknown parameter {key!r} (use "
                        + ", ".join(f"{c}.NAME" for c in self.components)
                        + (", uncertainty.NAME" if self.uncertainty else "") + ")")

    def parameters(self, scenario, run, fmus):
        """``{component: {parameter: value}}`` the FMUs get for ``run`` of ``scenario``:
        the scenario's values, the run's settings and what its uncertainty derives, each
        checked against and cast to the FMU's declared type."""
        where = scenario.source or scenario.name
        if run not in self.runs:
            raise LoopError(f"{where}: unknown run {run!r} "
                            f"(this loop has {', '.join(self.runs)})")
        iface = self.interface(fmus)
        given = {comp: dict(scenario.parameters.get(comp, {})) for comp in self.components}
        for comp, values in self.runs[run].items():
            for name in set(values) & set(given[comp]):
                raise LoopError(f"{where}: [{comp}] {name} is set by each run "
                                f"({', '.join(self.runs)}); remove it from the scenario")
            given[comp].update(values)
        out = {comp: {} for comp in self.components}
        for comp, values in given.items():
            for name, value in values.items():
                self.check_name(f"{comp}.{name}", fmus, where)
                out[comp][name] = iface[comp][name].cast(value, f"{where}: [{comp}] {name}")
        for name, value in scenario.uncertainty.items():
            self.check_name(f"uncertainty.{name}", fmus, where)
            if value:
                full = self._complete(out, iface)
                for comp, derived in self.uncertainty[name](value, full).items():
                    for pname, v in derived.items():
                        if pname in given[comp]:
                            raise LoopError(f"{where}: give either [uncertainty] {name} or "
                                            f"[{comp}] {pname}, not both")
                        out[comp][pname] = iface[comp][pname].cast(v, f"{comp}.{pname}")
        return out

    @staticmethod
    def _complete(values, iface):
        return {comp: {**{n: v.start for n, v in iface[comp].items()
                          if v.causality == "parameter"}, **values.get(comp, {})}
                for comp in iface}

    def values(self, scenario, run, fmus):
        """Every parameter of every component for ``run``: :meth:`parameters` over the FMUs'
        start values."""
        return self._complete(self.parameters(scenario, run, fmus), self.interface(fmus))

    def true_theta(self, scenario, fmus):
        """True value of the estimated parameter for the scenario's regressor, or None."""
        if self.estimate is None:
            return None
        selector, sources = self.estimate
        comp, _, name = selector.partition(".")
        values = self.values(scenario, next(iter(self.runs)), fmus)
        source = sources.get(values[comp][name])
        if source is None:
            return None
        table, _, pname = source.partition(".")
        if table == "uncertainty":
            return float(scenario.uncertainty.get(pname, 0.0))
        return float(values[table][pname])

    def typed_parameters(self, scenario, run, fmus):
        """``[(component, name, type, value)]``: :meth:`parameters` with their FMI types
        (Real, Integer, Boolean), for engines that set values per type."""
        iface = self.interface(fmus)
        return [(comp, name, iface[comp][name].type, value)
                for comp, values in self.parameters(scenario, run, fmus).items()
                for name, value in values.items()]

    def recorded(self):
        """``[(component, output)]`` of :attr:`record`, in order."""
        return [(comp, name) for comp, names in self.record.items() for name in names]
