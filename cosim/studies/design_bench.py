"""``idapbc bench --designs``: what ``idapbc design`` costs a user, per shipped description.

Each description is designed twice by the command itself in a fresh process: cold, with an
empty cache folder (``IDAPBC_CACHE``), and warm, with the design that run kept. The times
are wall-clock seconds of the whole command (interpreter start, imports, design, checks,
report), written to ``designs.json`` beside the other benchmarks.
"""
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cosim.core.results import _atomic_write
from cosim.systems import descriptions

#: The goals of a design on this machine [s]: cold (nothing kept), warm (design kept).
GOALS = {"cold": 60.0, "warm": 5.0}


def _timed(args, env):
    """Wall-clock seconds of the command ``args``; a ``RuntimeError`` with its last line of
    error output when it fails."""
    start = time.perf_counter()
    done = subprocess.run(args, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RuntimeError(f"{' '.join(args[2:])} failed ({done.returncode}): {last}")
    return seconds


def run_design_benchmark(out_dir, names=None, log=print):
    """Cold and warm seconds of ``idapbc design NAME`` for each shipped description (or
    ``names``); returns ``{name: {"cold": s, "warm": s}}`` and writes ``designs.json``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = {}
    names = list(names or descriptions.available())
    log(f"idapbc design, cold (empty cache) and warm (design kept), {len(names)} "
        f"descriptions; goals: cold <= {GOALS['cold']:g} s, warm <= {GOALS['warm']:g} s")
    for i, name in enumerate(names, 1):
        with tempfile.TemporaryDirectory(prefix="idapbc-design-bench-") as cache:
            env = {**os.environ, "IDAPBC_CACHE": cache, "IDAPBC_DESIGN_CACHE": "on"}
            command = [sys.executable, "-m", "cosim", "design", name,
                       "--out", str(Path(cache) / "report.md")]
            rows[name] = {kind: _timed(command, env) for kind in ("cold", "warm")}
        met = all(rows[name][k] <= GOALS[k] for k in GOALS)
        log(f"  [{i}/{len(names)}] {name:<16} cold {rows[name]['cold']:6.1f} s   warm "
            f"{rows[name]['warm']:5.1f} s   {'within the goals' if met else 'OVER A GOAL'}")
    _atomic_write(out_dir / "designs.json",
                  lambda f: f.write(json.dumps({"goals_s": GOALS, "designs_s": rows},
                                               indent=2) + "\n"))
    log(f"wrote {out_dir / 'designs.json'}")
    return rows
