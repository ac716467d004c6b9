"""The pool: instantiated components kept in this process for the next run of the same FMUs.

``CoSimulation.run(reuse=True)`` takes the components of its FMU files and connections from
the pool (reset with fmi2Reset/fmi3Reset) and gives them back after the run, when no
component is a pythonfmu FMU; what is left is freed at exit. :func:`pool` is the process's
one :class:`Pool`.
"""
import atexit
import os

from cosim.core.bindings import free_all
from cosim.core.loading import MasterError


def _mtime(path):
    """Modification time of an FMU file [ns] (a rebuilt FMU is not the pooled one), or None."""
    try:
        return os.stat(path).st_mtime_ns
    except OSError:
        return None


def pool_key(fmus, connections):
    """The pool's key of the FMU files ``{component: path}`` and the connections."""
    return (tuple(sorted((k, str(v), _mtime(v)) for k, v in fmus.items())),
            tuple(connections))


class Pool:
    """Kept components ``{name: component}`` by :func:`pool_key`."""

    def __init__(self):
        self._kept = {}

    def __len__(self):
        return len(self._kept)

    def take(self, key):
        """The kept components of ``key``, reset, or None (none kept, or a reset failed:
        those are freed)."""
        comps = self._kept.pop(key, None)
        if comps is not None:
            try:
                for c in comps.values():
                    c.reset()
            except MasterError:
                free_all(comps)
                return None
        return comps

    def keep(self, key, comps):
        """Keep ``comps`` for the next :meth:`take` of ``key`` (freeing any kept before)."""
        old = self._kept.pop(key, None)
        if old is not None and old is not comps:
            free_all(old)
        self._kept[key] = comps

    def clear(self):
        """Free every kept component."""
        while self._kept:
            free_all(self._kept.popitem()[1])


_POOL = Pool()
atexit.register(_POOL.clear)


def pool():
    """The process's :class:`Pool`."""
    return _POOL
