"""The record of a run: every Real output of every component at ``t_0 .. t_N``, in one table.

A :class:`Recorder` owns one preallocated table with a row ``(time, outputs of each
component...)`` per communication point. Each component has a :class:`Block`, its columns:
at point ``k`` the component's get call writes its outputs into its block of row ``k``
(:meth:`Block.read`), the step loops read them there, and the times are written at the end.
"""
import os
from ctypes import c_double
from dataclasses import dataclass

import numpy as np

from cosim.core.loading import OK_OR_WARNING, MasterError

#: Recording may use at most this share of the machine's physical memory.
MEMORY_SHARE = 0.5


@dataclass
class RunResult:
    """Recorded outputs: ``outputs[component]`` is a structured array with a ``time`` field;
    ``table`` is all of them in one array (``merged``)."""

    outputs: dict
    status: str = "ok"
    message: str = ""
    steps: int = 0
    table: np.ndarray = None

    def merged(self):
        """One structured array with ``time`` and all outputs (clashing names get a prefix):
        the master's record itself, a view (no copy)."""
        return self.table


def merged_labels(names):
    """``["time", ...]``: the outputs' labels in a merged table, component by component
    (``names = {component: output names}``); a name two components share gets the
    component as a prefix."""
    seen = {}
    for outputs in names.values():
        for name in outputs:
            seen[name] = seen.get(name, 0) + 1
    return ["time"] + [name if seen[name] == 1 else f"{comp}.{name}"
                       for comp, outputs in names.items() for name in outputs]


def _physical_memory():
    """Physical memory of this machine [bytes], or None where the OS does not say."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):
        return None


class Block:
    """One component's columns of the record and its outputs at the current point.

    ``rec[base + j]`` is output ``j`` at the current point (:meth:`begin`); :meth:`read`
    fills the block with the component's get call, once until ``fresh`` is cleared (an input
    of a direct-feedthrough FMU changed).
    """

    def __init__(self, comp, rec, addr, stride, offset):
        self.comp, self.rec, self.addr = comp, rec, addr
        self.stride, self.offset = stride, offset
        self._get, self._instance = comp.get, comp.instance
        self._vr, self._n = comp.out_vr, comp.nout
        self.base, self.at, self.fresh = offset, addr + 8 * offset, False

    def begin(self, k):
        """Communication point ``k``: outputs go to row ``k`` of the record, unread."""
        self.base = base = k * self.stride + self.offset
        self.at = self.addr + 8 * base
        self.fresh = False

    def read(self):
        """Read every Real output into the current row (once until ``fresh`` is cleared)."""
        if not self.fresh:
            status = self._get(self._instance, self._vr, self._n, self.at)
            if status > OK_OR_WARNING:
                self.comp.fail("get", status)
            self.fresh = True

    def c_data(self):
        """The component as :class:`cosim.core.native_loop.Program` wants it, recording
        into this block."""
        return self.comp.c_data(self.addr + 8 * self.offset, self.stride)


class Recorder:
    """The record of a run of ``n`` steps of the components ``comps`` (a list).

    ``blocks`` are the components' :class:`Block`, in the order of ``comps``.
    """

    def __init__(self, comps, n):
        rows = n + 1
        width = 1 + sum(c.nout for c in comps)
        need = 8 * rows * width
        memory = _physical_memory()
        if memory is not None and need > MEMORY_SHARE * memory:
            raise MasterError(f"recording {rows:.4g} communication points of "
                              f"{width - 1} outputs needs {need / 1e9:.3g} GB of "
                              f"memory, more than half of this machine's {memory / 1e9:.3g} GB: "
                              "shorten the run (stop) or lengthen the step")
        try:   # numpy's empty array: the pages are zeroed by the OS when first written
            self.table = np.empty((rows, width))
        except MemoryError:
            raise MasterError(f"not enough memory to record {rows:.4g} communication "
                              "points: shorten the run (stop) or lengthen the step") from None
        view = (c_double * self.table.size).from_buffer(self.table)   # the Python loop's
        addr = self.table.ctypes.data
        self.blocks, offset = [], 1
        for c in comps:
            self.blocks.append(Block(c, view, addr, width, offset))
            offset += c.nout
        self.width = width

    def block(self, name):
        """The :class:`Block` of component ``name``, or None."""
        return next((b for b in self.blocks if b.comp.name == name), None)

    def result(self, rows, start, step):
        """``(outputs, table)`` of the first ``rows`` rows: ``{component: structured array
        with time}`` and the merged table (:meth:`RunResult.merged`), views of the record."""
        table = self.table[:rows]
        table[:, 0] = start + np.arange(rows) * step
        comps = [b.comp for b in self.blocks]
        labels = merged_labels({c.name: [v.name for v in c.outputs] for c in comps})
        merged = table.view([(label, float) for label in labels]).reshape(rows)
        outputs = {}
        for b in self.blocks:
            c = b.comp
            dtype = np.dtype({"names": ["time"] + [v.name for v in c.outputs],
                              "formats": [float] * (c.nout + 1),
                              "offsets": [0] + [8 * (b.offset + j) for j in range(c.nout)],
                              "itemsize": 8 * self.width})
            outputs[c.name] = table.view(dtype).reshape(rows)
        return outputs, merged
