"""The step loops over the communication points: in Python and in C (:mod:`cosim.core.native_loop`).

At every communication point ``t_k`` the links are resolved and every output recorded:

* Gauss-Seidel: each link reads its sources' outputs *now* and sets them, in the order of the
  connections, then the rest of the outputs are read;
* Jacobi: every output is read first, then all inputs are set;

then every component steps from ``t_k`` to ``t_k + h``. Both loops make the same FMI calls
in the same order with the same arguments and give the same records, statuses and messages
bit for bit. Where the C loop cannot be compiled, ``auto`` runs the Python loop and warns
once per process (once per failure of :func:`cosim.core.native_loop.library`, which is
found once).
"""
import math
import time
import warnings
from ctypes import c_double, c_uint
from dataclasses import dataclass

from cosim.core import native_loop
from cosim.core.bindings import TerminateRequested
from cosim.core.loading import OK_OR_WARNING, MasterError
from cosim.core.recorder import RunResult

GAUSS_SEIDEL, JACOBI = "gauss-seidel", "jacobi"
#: Step loops: the C loop (:mod:`cosim.core.native_loop`), the Python loop, or (``auto``) the
#: C loop where no component is a pythonfmu FMU and the C loop compiles here. Both make the
#: same FMI calls and give the same results bit for bit.
C_LOOP, PYTHON_LOOP, AUTO = "c", "python", "auto"


@dataclass(frozen=True)
class Settle:
    """The settling event of a run (docs/certificates.md): with ``Hd`` and ``theta_hat`` the
    outputs ``hd`` and ``theta_hat`` of ``component``, the run ends at the first recorded
    point where

        W = Hd - hd_min + (theta_hat - theta)^2 / (2 K) < w_level,   Hd - hd_min < s_level
        and   theta_low < theta_hat < theta_high

    (``hd_min`` the lowest Hd [J], ``theta`` the true parameter, ``K`` the adaptation gain,
    the levels in J), at a point no later than ``until`` [s]. The C loop evaluates the same
    expressions in the same order."""

    component: str
    hd: str
    theta_hat: str
    hd_min: float
    theta: float
    K: float
    w_level: float
    s_level: float
    theta_low: float = -math.inf
    theta_high: float = math.inf
    until: float = math.inf

    def event(self, hd, theta_hat):
        """W [J] where the event holds at these outputs, else None."""
        s = hd - self.hd_min
        e = theta_hat - self.theta
        w = s + e * e * (0.5 / self.K)
        inside = self.theta_low < theta_hat < self.theta_high
        return w if w < self.w_level and s < self.s_level and inside else None

    def message(self, w, t):
        """The run's message when the event holds with ``W = w`` [J] at ``t`` [s]."""
        return (f"settled: W = {w:.6g} J < {self.w_level:.6g} J, Hd - Hd_min < "
                f"{self.s_level:.6g} J at t = {t:.6g} s")


def _split(ref):
    comp, _, var = ref.partition(".")
    if not var:
        raise MasterError(f"connection end {ref!r} must be 'component.variable'")
    return comp, var


def wiring(comps, connections):
    """``[(destination, [(source, output index)], [input value reference])]``: the
    connections ``[(source ref, destination ref)]`` between the components ``{name:
    component}`` grouped by destination, checked (:class:`MasterError` naming a bad end)."""
    grouped = {}
    for src_ref, dst_ref in connections:
        (s, sv), (d, dv) = _split(src_ref), _split(dst_ref)
        for c, v, kind in ((s, sv, "output"), (d, dv, "input")):
            if c not in comps:
                raise MasterError(f"connection names unknown component {c!r}")
            var = comps[c].vars.get(v)
            if var is None or var.causality != kind:
                raise MasterError(f"{c}.{v} is not an {kind} of {c}")
        grouped.setdefault(d, []).append((s, comps[s].out_index[sv],
                                          comps[d].vars[dv].valueReference))
    return [(d, [(s, j) for s, j, _ in conns], [vr for _, _, vr in conns])
            for d, conns in grouped.items()]


class Link:
    """All connections into one destination, set with one fmi2SetReal/fmi3SetFloat64.

    :meth:`gather` copies the sources' current outputs (read if needed) from their record
    blocks into the input buffer, :meth:`apply` sets it; initialisation and every step use
    these two. ``dst`` and the sources are :class:`cosim.core.recorder.Block`.
    """

    def __init__(self, dst, sources, dst_vrs):
        self.dst = dst
        groups = {}
        for i, (src, j) in enumerate(sources):       # [(block, output index)]
            groups.setdefault(src, []).append((i, j))
        self.groups = list(groups.items())
        self.n = len(dst_vrs)
        self.vr = (c_uint * self.n)(*dst_vrs)
        self.buf = (c_double * self.n)()
        self._set, self._instance = dst.comp.set, dst.comp.instance
        self._feedthrough = dst.comp.feedthrough

    def gather(self):
        """Copy the sources' current outputs into the input buffer."""
        buf = self.buf
        for src, pairs in self.groups:
            src.read()
            rec, base = src.rec, src.base
            for i, j in pairs:
                buf[i] = rec[base + j]

    def apply(self):
        """Set the input buffer on the destination."""
        status = self._set(self._instance, self.vr, self.n, self.buf)
        if status > OK_OR_WARNING:
            self.dst.comp.fail("set", status)
        if self._feedthrough:
            self.dst.fresh = False


def connect(recorder, wires):
    """The :class:`Link` of each destination of :func:`wiring`'s ``wires``, on the
    recorder's blocks."""
    block = {b.comp.name: b for b in recorder.blocks}
    return [Link(block[d], [(block[s], j) for s, j in sources], vrs)
            for d, sources, vrs in wires]


def use_c_loop(step_loop, comps):
    """Whether a run of the components ``{name: component}`` steps in the C loop
    (``step_loop`` and the components decide)."""
    if step_loop == PYTHON_LOOP:
        return False
    if step_loop == AUTO and any(c.pythonfmu for c in comps.values()):
        return False                # pythonfmu FMUs keep the Python loop unless asked
    try:
        native_loop.library()
    except native_loop.NativeLoopUnavailable as err:
        if step_loop == C_LOOP:
            raise MasterError(str(err)) from None
        if not err.announced:
            err.announced = True
            warnings.warn(f"{err}; the Python step loop runs instead", stacklevel=3)
        return False
    return True


def _watch(recorder, stop_when):
    """``(block, output index, limit)`` of ``stop_when``, or None."""
    if stop_when is None:
        return None
    w_comp, w_var, w_limit = stop_when
    b = recorder.block(w_comp)
    if b is None or w_var not in b.comp.out_index:
        raise MasterError(f"stop condition names unknown output {w_comp}.{w_var}")
    return b, b.comp.out_index[w_var], float(w_limit)


def _exceeded(watch, value, t):
    """The message of the stop condition ``watch`` met by ``value`` at ``t`` [s]."""
    b, j, limit = watch
    return (f"{b.comp.name}.{b.comp.outputs[j].name} = {value:.6g} exceeded {limit:.6g} at "
            f"t = {t:.6g} s")


def _settle(recorder, settle):
    """``(block, Hd index, theta_hat index, settle)`` of a :class:`Settle`, or None."""
    if settle is None:
        return None
    b = recorder.block(settle.component)
    for var in (settle.hd, settle.theta_hat):
        if b is None or var not in b.comp.out_index:
            raise MasterError(f"settling event names unknown output "
                              f"{settle.component}.{var}")
    return b, b.comp.out_index[settle.hd], b.comp.out_index[settle.theta_hat], settle


def _result(recorder, recorded, start, step, n, progress, status, message):
    """The :class:`RunResult` of ``recorded`` complete rows (and the last progress)."""
    if progress is not None:
        progress(n, n)
    outputs, table = recorder.result(recorded, start, step)
    return RunResult(outputs=outputs, status=status, message=message,
                     steps=max(recorded - 1, 0), table=table)


def run_python(recorder, links, jacobi, start, step, n, progress, stop_when, settle_when):
    """Points ``0 .. n`` in Python: the :class:`RunResult` of the run.

    ``progress(k, n)`` is called about a hundred times; ``stop_when = (component, output,
    limit)`` and ``settle_when`` (a :class:`Settle`) end the run early.
    """
    blocks = recorder.blocks
    clist = [b.comp for b in blocks]
    watch = _watch(recorder, stop_when)
    settle = _settle(recorder, settle_when)
    report = max(1, n // 100)
    status, message, recorded = "ok", "", 0
    try:
        for k in range(n + 1):
            t = start + k * step
            for b in blocks:
                b.begin(k)
            if jacobi:                   # every output before any input changes
                for b in blocks:
                    b.read()
                for link in links:
                    link.gather()
                for link in links:
                    link.apply()
            else:                        # each connection reads its source now
                for link in links:
                    link.gather()
                    link.apply()
                for b in blocks:
                    b.read()
            recorded = k + 1                   # row k is complete
            if watch is not None:
                w, j, limit = watch
                value = w.rec[w.base + j]
                if not abs(value) <= limit:
                    status, message = "stopped", _exceeded(watch, value, t)
                    break
            if settle is not None and t <= settle[3].until:
                b, i, j, ev = settle
                w = ev.event(b.rec[b.base + i], b.rec[b.base + j])
                if w is not None:
                    status, message = "settled", ev.message(w, t)
                    break
            if k == n:
                break
            for c in clist:
                c.advance(t, step)
            if progress is not None and k % report == 0:
                progress(k, n)
    except TerminateRequested as err:
        status, message = "stopped", str(err)
    except MasterError as err:
        status, message = "error", str(err)
    return _result(recorder, recorded, start, step, n, progress, status, message)


def program(recorder, links):
    """The C loop's data (:class:`cosim.core.native_loop.Program`) of the recorder's
    blocks and the links."""
    blocks = recorder.blocks
    index = {id(b): i for i, b in enumerate(blocks)}
    return native_loop.Program(
        [b.c_data() for b in blocks],
        [{"dst": index[id(ln.dst)], "vr": ln.vr, "buf": ln.buf,
          "sources": [source for _, source in sorted(
              (i, (index[id(src)], j)) for src, pairs in ln.groups for i, j in pairs)]}
         for ln in links])


def run_c(recorder, links, jacobi, start, step, n, progress, stop_when, settle_when):
    """:func:`run_python` in C: the same FMI calls, in chunks of a hundredth of the run."""
    blocks = recorder.blocks
    watch = _watch(recorder, stop_when)
    watched = None if watch is None else (blocks.index(watch[0]), *watch[1:])
    settle = _settle(recorder, settle_when)
    event = None
    if settle is not None:
        b, i, j, ev = settle
        event = native_loop.lc_settle(blocks.index(b), i, j, ev.hd_min, ev.theta,
                                      0.5 / ev.K, ev.w_level, ev.s_level, ev.theta_low,
                                      ev.theta_high, ev.until)
    prog = program(recorder, links)
    report = max(1, n // 100)
    k = 0
    while True:
        r = prog.run(jacobi, start, step, k, k + report, n, watched, event)
        if r.why != native_loop.RUNNING:
            break
        k += report
        if progress is not None:
            progress(k, n)
    status, message = _outcome(r, blocks, watch, settle, step)
    return _result(recorder, r.recorded, start, step, n, progress, status, message)


def _outcome(r, blocks, watch, settle, step):
    """``(status, message)`` of the C loop's last :class:`native_loop.lc_result` ``r``."""
    if r.why == native_loop.STOPPED:
        return "stopped", _exceeded(watch, r.value, r.t)
    if r.why == native_loop.SETTLED:
        return "settled", settle[3].message(r.value, r.t)
    if r.why == native_loop.TERMINATE:
        return "stopped", blocks[r.comp].comp.terminated(r.t + step)
    if r.why == native_loop.ERROR:
        call = native_loop.CALLS[r.call]
        try:
            blocks[r.comp].comp.fail(call, r.fmi_status,
                                     f" at t = {r.t:.6g} s" if call == "step" else "")
        except MasterError as err:
            return "error", str(err)
    return "ok", ""


def floor(recorder, links, start, step, n):
    """Wall time [s] of the bare FMI calls of ``n`` communication steps in C (``lc_floor``:
    each link's get and set, every component's step; no recording, no bookkeeping)."""
    prog = program(recorder, links)
    t0 = time.perf_counter()
    status = prog.floor(start, step, n)
    seconds = time.perf_counter() - t0
    if status:
        raise MasterError(f"the FMI floor failed with status {status}")
    return seconds
