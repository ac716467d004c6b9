"""The scenario figure's process: drawing overlaps the co-simulation and the writing.

The parent never imports matplotlib: :class:`FigureWorker` starts a Python process that
imports :mod:`cosim.running.plots` (numpy, matplotlib) alone while the parent simulates,
and draws what it is sent. :func:`figure_text` is what the figure takes from a scenario.
"""
import contextlib
import pickle
import signal
import subprocess
import sys
import threading

from cosim.running import parts as run_parts

#: theta_hat's label when the closed loop names none for the regressor (phi = 0: nothing).
NO_ESTIMATE = r"$\hat\theta$ [-]"

#: The drawing process: ``sys.path`` first, then :func:`cosim.running.plots.serve`'s jobs
#: on stdin, its answers on the original stdout (its own output goes to stderr).
_CHILD = ("import os, pickle, sys\n"
          "jobs, answers = sys.stdin.buffer, os.fdopen(os.dup(1), 'wb')\n"
          "os.dup2(2, 1)\n"
          "sys.path[:] = pickle.load(jobs)\n"
          "from cosim.running.plots import serve\n"
          "serve(jobs, answers)\n")


def figure_text(scenario):
    """What the figure takes from a scenario, as plain data: ``{"title", "thesis", "phi",
    "estimate_label"}`` (``phi`` the controller's regressor code, 0 when not set)."""
    phi = int(scenario.parameters.get("controller", {}).get("phi", 0))
    labels = run_parts.models(scenario.loop).estimate_labels
    return {"title": scenario.title or scenario.name, "thesis": scenario.thesis, "phi": phi,
            "estimate_label": labels.get(phi, NO_ESTIMATE)}


@contextlib.contextmanager
def children_ignore_sigint():
    """Processes started inside this block start with SIGINT ignored (an ignored signal is
    inherited through exec, and Python then installs no KeyboardInterrupt handler): Ctrl-C,
    which the terminal sends to every process of the job, interrupts the parent alone, which
    shuts its children down, and no child prints a traceback."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


class FigureWorker:
    """Draws figures in a child process started at once, so that its imports (about 0.3 s)
    and the drawing overlap the co-simulation and the writing of the result files.
    ``submit(...)`` takes :func:`cosim.running.plots.draw`'s arguments (the jobs go down a
    pipe from a thread, since the child reads them only once it has imported matplotlib);
    :meth:`wait` returns once every figure is written and raises what drawing raised.
    Where no child can be started, or it dies, ``fallback(*args, **kwargs)`` draws them
    here instead.
    """

    def __init__(self, fallback):
        self.fallback = fallback
        self.jobs, self.child, self.sender, self.payloads = [], None, None, []
        try:
            with children_ignore_sigint():      # Ctrl-C is the parent's: the child is quiet
                self.child = subprocess.Popen([sys.executable, "-c", _CHILD],
                                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        except OSError:
            return
        self.payloads.append(pickle.dumps(list(sys.path)))

    def submit(self, *args, **kwargs):
        self.jobs.append((args, kwargs))
        if self.child is not None:
            self.payloads.append(pickle.dumps((args, kwargs), protocol=pickle.HIGHEST_PROTOCOL))
            self._send()

    def _send(self, child=None):
        """Write the pending payloads to the child from a thread (the pipe holds 64 kB)."""
        if self.sender is not None:
            self.sender.join()
        payloads, self.payloads = self.payloads, []
        self.sender = threading.Thread(target=self._write, args=(child or self.child, payloads),
                                       daemon=True)
        self.sender.start()

    @staticmethod
    def _write(child, payloads):
        try:
            for data in payloads:
                child.stdin.write(data)
            child.stdin.flush()
        except (OSError, ValueError):            # the child died: wait() draws here
            pass

    def wait(self):
        draw = self.fallback
        child, self.child = self.child, None
        if child is None:
            for args, kwargs in self.jobs:
                draw(*args, **kwargs)
            return
        if not self.jobs:                       # nothing to draw (an interrupted run)
            child.kill()
            child.wait()
            return
        answers = []
        try:
            self.payloads.append(pickle.dumps(None))
            self._send(child)
            self.sender.join()
            with contextlib.suppress(OSError):
                child.stdin.close()
            for _ in self.jobs:
                answers.append(pickle.load(child.stdout))
        except (EOFError, OSError, pickle.UnpicklingError):
            pass                                 # the child died: the rest is drawn here
        finally:
            if child.poll() is None and len(answers) < len(self.jobs):
                child.kill()
            child.wait()
            child.stdout.close()
        for kind, value in answers:
            if kind == "error":
                raise value
        for args, kwargs in self.jobs[len(answers):]:
            draw(*args, **kwargs)
