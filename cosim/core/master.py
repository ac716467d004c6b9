"""A fixed-step co-simulation master for FMI 2.0 and FMI 3.0 co-simulation FMUs, on fmpy.

Components are connected by variable name (``"plant.q1" -> "controller.q1"``). At every
communication point ``t_k``:

* Gauss-Seidel (default): connections are resolved in the order given; each reads its source
  output *now*, so a direct-feedthrough controller placed after the plant's outputs gives an
  exact zero-order-hold controller with no delay (docs/design.md section 7).
* Jacobi: every source output is read first, then all inputs are set, so a direct-feedthrough
  output lags one step.

Then every component steps from ``t_k`` to ``t_k + h``. Every output of every component is
recorded at ``t_0 .. t_N``. :class:`CoSimulation` wires the parts: loading
(:mod:`cosim.core.loading`), the FMI 2.0/3.0 bindings (:mod:`cosim.core.bindings`), the
record (:mod:`cosim.core.recorder`), the step loops in Python and in C
(:mod:`cosim.core.steploop`) and the kept instances (:mod:`cosim.core.pool`). FMI 2.0 and
FMI 3.0 components can be mixed in one system.
"""
import math
from dataclasses import dataclass, field

from fmpy.simulation import apply_start_values

from cosim.core import bindings, steploop
from cosim.core.bindings import free_all
from cosim.core.loading import MasterError
from cosim.core.pool import pool, pool_key
from cosim.core.recorder import Recorder, RunResult
from cosim.core.steploop import AUTO, C_LOOP, GAUSS_SEIDEL, JACOBI, PYTHON_LOOP, Settle

__all__ = ["AUTO", "C_LOOP", "GAUSS_SEIDEL", "JACOBI", "PYTHON_LOOP", "CoSimulation",
           "MasterError", "RunResult", "Settle"]


@dataclass
class CoSimulation:
    """A set of FMUs, their connections and parameters.

    Parameters
    ----------
    fmus : dict
        ``{component_name: path_to_fmu}``.
    connections : list of (str, str)
        ``("plant.q1", "controller.q1")`` pairs, source output to destination input, in
        Gauss-Seidel resolution order.
    parameters : dict
        ``{component_name: {variable_name: value}}``, applied by name with fmpy's
        ``apply_start_values`` (the right setter per type); unknown names are an error.
    order : str
        ``"gauss-seidel"`` (default) or ``"jacobi"``.
    initial_exchange : bool
        Resolve the connections once in initialization mode (default), so the first step
        already uses consistent inputs. False keeps the inputs' start values for the first
        step, as fmpy's ``simulate_ssp`` does.
    step_loop : str
        ``"auto"`` (default): the C loop (:mod:`cosim.core.native_loop`) where no component
        is a pythonfmu FMU, else the Python loop; ``"c"`` or ``"python"`` to choose. Both
        make the same FMI calls in the same order: the results are equal bit for bit.
    """

    fmus: dict
    connections: list
    parameters: dict = field(default_factory=dict)
    order: str = GAUSS_SEIDEL
    initial_exchange: bool = True
    step_loop: str = AUTO

    @classmethod
    def of(cls, loop, scenario, run, fmus, order=None):
        """The co-simulation of ``run`` of ``scenario`` on ``loop``
        (:class:`~cosim.core.loop.ClosedLoop`) with ``fmus`` (``{model: path}``)."""
        return cls(fmus=loop.component_fmus(fmus), connections=list(loop.connections),
                   parameters=loop.parameters(scenario, run, fmus), order=order or GAUSS_SEIDEL)

    def run(self, stop, step, start=0.0, progress=None, stop_when=None, reuse=False,
            settle_when=None):
        """Co-simulate from ``start`` to ``stop`` [s] with communication step ``step`` [s].

        ``progress(k, n)`` is called about a hundred times. ``stop_when = (component,
        output, limit)`` ends the run early (``status = "stopped"``) once ``|output| > limit``
        or the output is not finite; so does an FMI 3.0 FMU that asks to terminate. An FMU
        error ends the run: the returned result keeps what was computed and has
        ``status = "error"`` and the message.

        ``settle_when``: a :class:`Settle`; the run ends with ``status = "settled"`` at the
        first recorded point (after ``stop_when``'s check) where its event holds.

        ``reuse``: keep the instantiated FMUs of a closed loop that needs no Python (native
        FMUs) in this process and reset them for the next run of the same FMUs and
        connections, instead of instantiating them anew (what sweeps do, run after run).
        """
        n = self._steps(stop, step, start)
        key = pool_key(self.fmus, self.connections)
        comps = pool().take(key) if reuse else None
        keep = False
        try:
            if comps is None:
                comps = {}
                self._instantiate(comps)
            recorder, links = self._prepare(comps, n, start, stop)
            c_loop = steploop.use_c_loop(self.step_loop, comps)
            keep = reuse and not any(c.pythonfmu for c in comps.values())
            loop = steploop.run_c if c_loop else steploop.run_python
            return loop(recorder, links, self.order == JACOBI, start, step, n, progress,
                        stop_when, settle_when)
        finally:
            if keep:
                pool().keep(key, comps)
            elif comps:
                free_all(comps)

    def floor(self, stop, step, start=0.0):
        """Wall time [s] of the bare FMI calls of ``(stop - start) / step`` communication
        steps in C (``lc_floor``: each link's get and set, every component's step; no
        recording, no bookkeeping): the floor the bench sets the step loops against."""
        n = self._steps(stop, step, start)
        comps = {}
        try:
            self._instantiate(comps)
            recorder, links = self._prepare(comps, 0, start, stop)  # row 0: the floor's outputs
            return steploop.floor(recorder, links, start, step, n)
        finally:
            free_all(comps)

    def _instantiate(self, comps):
        """Instantiate every FMU into ``comps`` (``{name: component}``, filled as they come,
        so that the caller frees those made before a failure)."""
        for name, path in self.fmus.items():
            comps[name] = bindings.Component(name, path)

    def _prepare(self, comps, n, start, stop):
        """``(recorder, links)`` of a run of ``n`` steps, the FMUs initialised."""
        wires = steploop.wiring(comps, self.connections)
        recorder = Recorder(list(comps.values()), n)
        links = steploop.connect(recorder, wires)
        self._initialize(comps, recorder, links, start, stop)
        return recorder, links

    def _steps(self, stop, step, start):
        """The number of communication steps, or the :class:`MasterError` of bad arguments."""
        if self.order not in (GAUSS_SEIDEL, JACOBI):
            raise MasterError(f"unknown master order {self.order!r} "
                              f"(use {GAUSS_SEIDEL} or {JACOBI})")
        if self.step_loop not in (AUTO, C_LOOP, PYTHON_LOOP):
            raise MasterError(f"unknown step loop {self.step_loop!r} "
                              f"(use {AUTO}, {C_LOOP} or {PYTHON_LOOP})")
        if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise MasterError(f"communication step {step!r} must be > 0")
        if not (math.isfinite(stop) and stop >= start + step * (1 - 1e-9)):
            raise MasterError(f"stop time {stop!r} must be at least one step ({step} s) "
                              f"after the start time {start!r}")
        n = int(round((stop - start) / step))
        if abs(start + n * step - stop) > 1e-9 * max(1.0, abs(stop)):
            raise MasterError(f"stop time {stop} is not a whole number of steps of {step} s")
        return n

    def _initialize(self, comps, recorder, links, start, stop):
        """Parameters, initialization mode and (``initial_exchange``) the links once."""
        for name in self.parameters:
            if name not in comps:
                raise MasterError(f"parameters given for unknown component {name!r}")
        for name, c in comps.items():
            values = dict(self.parameters.get(name, {}))
            for var in values:
                v = c.vars.get(var)
                if v is None or v.causality not in ("parameter", "input"):
                    raise MasterError(f"{name} has no parameter {var!r}")
            apply_start_values(c.fmu, c.md, values)
            try:
                c.enter_initialization(start, stop)
            except Exception as err:
                raise MasterError(f"{name}: enterInitializationMode failed: {err}") from None
        if self.initial_exchange:   # consistent initial inputs, resolved in Gauss-Seidel order
            for b in recorder.blocks:
                b.begin(0)
            for link in links:
                link.gather()
                link.apply()
        for name, c in comps.items():
            try:
                c.fmu.exitInitializationMode()
            except Exception:           # fmi2Error: refused if the FMU said why
                raise MasterError(f"{name}: initialization "
                                  + (f"refused{c.last_message()}" if c.messages else
                                     "failed - check its parameters")) from None
            if c.messages:
                raise MasterError(f"{name}: initialization refused{c.last_message()}")
        for b in recorder.blocks:
            b.fresh = False
