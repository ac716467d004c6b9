"""Run scenarios through the FMUs: the closed loop, files, metrics and figures."""
import math
import signal
import sys
import threading
import time
from pathlib import Path

from cosim.core import fmi
from cosim.core import metrics as metrics_mod
from cosim.core.master import GAUSS_SEIDEL, CoSimulation, MasterError
from cosim.core.results import sample, write_csv, write_json
from cosim.fmus.build import DEFAULT_DIR, default_fmus, ensure_fmus, stderr_log
from cosim.running import parts as run_parts
from cosim.running.figures import FigureWorker, children_ignore_sigint, figure_text

__all__ = ["DEFAULT_ROWS", "DeferredInterrupt", "FigureWorker", "Progress",
           "children_ignore_sigint", "closed_loop", "output_stride", "run_scenario",
           "signal_units", "simulate"]

#: Rows a result file gets at most when no output interval is given (about 1.5 MB per run).
DEFAULT_ROWS = 10_000


def output_stride(step, stop, output_interval=None):
    """Communication steps per written row: ``output_interval / step``, a whole number.

    Without an interval, the smallest stride that keeps the files at about
    :data:`DEFAULT_ROWS` rows (1 below 10 s at 1 ms).
    """
    n = int(round(stop / step))
    if output_interval is None:
        return max(1, math.ceil(n / DEFAULT_ROWS))
    stride = output_interval / step
    if not (math.isfinite(stride) and stride >= 1 - 1e-9
            and abs(stride - round(stride)) <= 1e-9 * stride):
        raise MasterError(f"output interval {output_interval:g} s must be a whole number of "
                          f"communication steps of {step:g} s")
    return int(round(stride))


def closed_loop(scenario, run, fmus, order=GAUSS_SEIDEL):
    """The :class:`~cosim.core.master.CoSimulation` of ``scenario`` with controller ``run``."""
    return CoSimulation.of(scenario.loop, scenario, run, fmus, order)


class DeferredInterrupt:
    """Ctrl-C held back while FMUs run in this interpreter, raised between steps.

    A KeyboardInterrupt raised inside a pythonfmu FMU's callback is caught by the FMU, which
    then reports a fatal error: the run would be recorded as an FMU failure and the next one
    started. Inside ``with DeferredInterrupt() as stop:`` SIGINT only sets a flag;
    ``stop.check()`` (called from the master's progress callback) raises KeyboardInterrupt in
    our own code. A second Ctrl-C raises at once.
    """

    def __init__(self):
        self.hit, self.old = False, None

    def _handler(self, signum, frame):
        if self.hit:
            raise KeyboardInterrupt
        self.hit = True

    def check(self):
        if self.hit:
            raise KeyboardInterrupt

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self.old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        if self.old is not None:
            signal.signal(signal.SIGINT, self.old)
        if exc[0] is None:
            self.check()
        return False


def _draw(*args, **kwargs):
    """:func:`cosim.running.plots.draw` in this process (matplotlib imported here)."""
    from cosim.running.plots import draw

    return draw(*args, **kwargs)


class Progress:
    """Progress of long work on one line of stderr: done/total, rate and time left.

    Shown on a terminal only: logs, pipes and CI get nothing. ``progress(k, n)``: ``k`` of
    ``n`` ``unit`` done; redrawn at most every ``every`` seconds and at the end.
    """

    def __init__(self, label, stream=None, unit="steps", every=0.2):
        self.label, self.stream, self.unit, self.every = label, stream or sys.stderr, unit, every
        self.t0 = time.perf_counter()
        self.shown = -math.inf
        isatty = getattr(self.stream, "isatty", None)
        try:
            self.live = bool(isatty and isatty())
        except (OSError, ValueError):       # a closed stream
            self.live = False

    def line(self, k, n, now=None):
        """The text of the line at ``k`` of ``n`` done."""
        elapsed = (time.perf_counter() if now is None else now) - self.t0
        frac = min(1.0, k / n) if n else 1.0
        rate = k / elapsed if elapsed > 0 else 0.0
        if k >= n:
            left = f"done in {_duration(elapsed)}"
        elif rate > 0:
            left = f"{_duration((n - k) / rate)} left"
        else:
            left = "time left unknown"
        return (f"{self.label:<22} [{'#' * int(30 * frac):<30}] {k}/{n} {self.unit}, "
                f"{rate:.3g} {self.unit}/s, {left}")

    def __call__(self, k, n):
        if not self.live:
            return
        now = time.perf_counter()
        if k < n and now - self.shown < self.every:
            return
        self.shown = now
        try:
            self.stream.write(f"\r{self.line(k, n, now)}\x1b[K" + ("\n" if k >= n else ""))
            self.stream.flush()
        except (OSError, ValueError):       # the terminal went away: stop drawing
            self.live = False


    def clear(self):
        """Erase the line (before other output: a log line, a table)."""
        if self.live:
            try:
                self.stream.write("\r\x1b[K")
                self.stream.flush()
            except (OSError, ValueError):
                self.live = False


def _duration(seconds):
    """``42 s``, ``3 min 05 s``, ``1 h 02 min``."""
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"


_LOOP_DEFAULT = object()


def simulate(scenario, run, fmus=None, step=None, stop=None, order=GAUSS_SEIDEL,
             progress=None, stop_when=_LOOP_DEFAULT, settle_when=None):
    """Co-simulate one run; returns ``(merged structured array, RunResult)``.

    By default the run ends early, with ``status = "stopped"``, on the closed loop's stop
    condition (the IWIP's: the pendulum has fallen, |q1| > pi/2); ``stop_when=None`` runs
    to the end. ``settle_when`` (a :class:`~cosim.core.master.Settle`) also ends it, with
    ``status = "settled"``. Native FMUs step in the C loop and stay instantiated for the next run of
    the same FMUs in this process (reset in between: :meth:`CoSimulation.run`'s ``reuse``).
    """
    fmus = default_fmus(scenario.loop, fmus)
    sim = closed_loop(scenario, run, fmus, order)
    if stop_when is _LOOP_DEFAULT:
        stop_when = run_parts.models(scenario.loop).stop_when
    res = sim.run(stop=scenario.stop if stop is None else stop,
                  step=scenario.step if step is None else step, progress=progress,
                  stop_when=stop_when, reuse=True, settle_when=settle_when)
    return res.merged(), res


def signal_units(loop, fmus):
    """``{signal: unit}`` of the loop's recorded signals, as the FMUs' model descriptions
    declare them (the figures' axis labels); a signal without a unit is left out."""
    out = {}
    for comp, names in loop.record.items():
        md = fmi.model_description(fmus[loop.components[comp]])
        declared = {v.name: v.unit for v in md.modelVariables}
        out.update({name: declared[name] for name in names if declared.get(name)})
    return out


def run_scenario(scenario, out_dir="results", fmu_dir=DEFAULT_DIR, step=None, stop=None,
                 order=GAUSS_SEIDEL, show_progress=True, fmi=2, output_interval=None,
                 runtime="python"):
    """Run every controller of a scenario; write CSVs, ``metrics.json`` and figures.

    ``fmi`` selects the FMUs: 2 (FMI 2.0, pythonfmu) or 3 (FMI 3.0, pythonfmu3), and
    ``runtime`` python or native (C, :mod:`cosim.fmus.native`), built into ``fmu_dir`` when
    missing or stale (and said so on stderr). The metrics are computed
    from every communication point; the CSVs and figures hold every ``output_interval`` [s]
    (default: the scenario's, else :func:`output_stride`'s choice), as fmpy's
    ``output_interval``.

    Returns ``{"results": {run: array at every step}, "metrics": {run: dict}, "dir": Path,
    "status": "ok" | "error", "summary": dict}``.
    """
    step = scenario.step if step is None else step
    stop = scenario.stop if stop is None else stop
    if output_interval is None:
        output_interval = scenario.output_interval
    stride = output_stride(step, stop, output_interval)
    fmus = ensure_fmus(fmu_dir, fmi, loop=scenario.loop, log=stderr_log, runtime=runtime)
    target = Path(out_dir) / scenario.name
    theta = scenario.loop.true_theta(scenario, fmus)
    t0 = time.perf_counter()
    figures = FigureWorker(fallback=_draw)
    units = signal_units(scenario.loop, fmus)
    try:
        results, mets, status, cosim_s = _runs(scenario, fmus, step, stop, order,
                                               show_progress, theta, units)
        written = {run: sample(data, stride) for run, data in results.items()}
        _write_outputs(scenario, target, written, theta, units, figures)
    finally:
        figures.wait()
    summary = {"scenario": scenario.name, "title": scenario.title, "thesis": scenario.thesis,
               "status": status, "master": order, "fmi": f"{fmi}.0", "runtime": runtime,
               "step": step,
               "stop": stop, "output_interval": stride * step, "theta_true": theta,
               "wall_time_s": round(time.perf_counter() - t0, 3),
               "cosimulation_s": round(cosim_s, 3), "units": units, "runs": mets}
    write_json(target / "metrics.json", summary)
    return {"results": results, "metrics": mets, "dir": target, "status": status,
            "summary": summary}


def _runs(scenario, fmus, step, stop, order, show_progress, theta, units):
    """``(results, metrics, status, seconds)``: each run of ``scenario`` co-simulated (its
    array at every step), its metrics, "error" if a run ended in error (else "ok"), and the
    seconds spent co-simulating."""
    equilibrium = run_parts.models(scenario.loop).target
    results, mets, status, cosim_s = {}, {}, "ok", 0.0
    for run in scenario.runs:
        bar = Progress(f"{scenario.name} {run}") if show_progress else None

        def progress(k, n, bar=bar):
            interrupt.check()
            if bar is not None:
                bar(k, n)

        t1 = time.perf_counter()
        with DeferredInterrupt() as interrupt:
            data, res = simulate(scenario, run, fmus, step, stop, order, progress)
        cosim_s += time.perf_counter() - t1
        results[run] = data
        bands = metrics_mod.coordinate_bands(data, equilibrium, units)
        mets[run] = metrics_mod.compute(data, theta, status=res.status,
                                        target=equilibrium, bands=bands)
        if res.message:
            mets[run]["message"] = res.message
        if res.status == "error":
            status = "error"
    return results, mets, status, cosim_s


def _write_outputs(scenario, target, written, theta, units, figures):
    """The figures submitted to ``figures`` and, while they are drawn, the CSVs of the
    ``written`` rows, into ``target``."""
    first = ("time",) + tuple(name for _, name in scenario.loop.recorded())
    target.mkdir(parents=True, exist_ok=True)
    text = figure_text(scenario)
    figures.submit(text, written, target / f"{scenario.name}.png", theta, units=units)
    if scenario.zoom:
        figures.submit(text, written, target / f"{scenario.name}_zoom.png", theta,
                       window=scenario.zoom, units=units)
    for run, data in written.items():          # while the figures are drawn
        write_csv(target / f"{run}.csv", data, first)
