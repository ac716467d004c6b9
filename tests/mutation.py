"""Mutation-testing helpers around mutmut 3 (docs/testing.md): a random sample of mutant
names, and the score per module from mutmut's own result files.

    python -m tests.mutation sample 150 runtime=200 designer loader > names.txt
    xargs -d '\\n' -a names.txt mutmut run
    python -m tests.mutation score [--names names.txt] [module ...]

The designer's and the runtime writer's mutants each run sympy designs (seconds per
mutant), so for those modules a seeded random sample stands for all of them: its score is
an unbiased estimate, given here with its 95 % (Wilson) interval. ``mutmut run`` must have
generated the mutants first (any run does, for every module of ``source_paths``).
"""
import argparse
import json
import math
import random
import sys
from collections import Counter
from pathlib import Path

MUTANTS = Path("mutants")
#: mutmut's exit codes per mutant: 1 killed, 0 survived, 33 no test covers it, 36/-24
#: timeout (a mutant that makes a loop run forever: caught), None not run yet.
STATUS = {1: "killed", 0: "survived", 33: "no tests", 36: "timeout", -24: "timeout",
          None: "not run"}


def results(root=MUTANTS):
    """``{module: {mutant name: status}}`` from mutmut's ``.py.meta`` files under ``root``."""
    out = {}
    for meta in sorted(root.rglob("*.py.meta")):
        module = ".".join(meta.relative_to(root).with_suffix("").with_suffix("").parts)
        codes = json.loads(meta.read_text()).get("exit_code_by_key", {})
        out[module] = {name: STATUS.get(code, f"exit {code}") for name, code in codes.items()}
    return out


#: The sampled parts of docs/testing.md (part 3) by name: the modules each is made of.
GROUPS = {
    "designer": ("controller.symbolic", "controller.constant", "controller.varying",
                 "controller.symbolic_design", "controller.calculus", "controller.values",
                 "controller.estimation"),
    "loader": ("controller.system", "controller.description", "controller.reader",
               "controller.sections"),
    "runtime": ("controller.runtime",),
}


def members(group, found):
    """The modules of ``found`` that a group names: one of :data:`GROUPS`, or ``a+b`` (each
    a module, or a package and the modules in it, its ``__init__`` included)."""
    out = []
    for name in GROUPS.get(group, group.split("+")):
        out += [m for m in found if (m == name or m.startswith(name + ".")) and m not in out]
    return out


def sample(modules, n, seed=15, root=MUTANTS):
    """``n`` mutant names of each group of modules (:func:`members`; all of its mutants if
    it has fewer; ``group=N`` takes N of that one), drawn in the order given from one
    generator seeded with ``seed``."""
    found = results(root)
    rng = random.Random(seed)
    names = []
    for spec in modules:
        group, _, size = spec.partition("=")
        chosen = members(group, found)
        if not chosen:
            raise SystemExit(f"no mutants of {group} under {root}/: run mutmut run first")
        pool = sorted(name for m in chosen for name in found[m])
        names += rng.sample(pool, min(int(size) if size else n, len(pool)))
    return names


def wilson(k, n, z=1.96):
    """95 % Wilson score interval of a proportion k / n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (centre - half, centre + half)


def score(modules=None, names=None, root=MUTANTS):
    """Rows ``(module, mutants, run, killed, timeout, survived, no tests, score, interval)``
    over all mutants of each module, or over ``names`` only (a sample), and a "total" row;
    without ``modules``, those with no mutant run are left out. The score is the share of
    the mutants run (and covered by a test) that were caught: killed or timed out."""
    rows, total = [], Counter()
    for module, status in results(root).items():
        if modules and module not in modules:
            continue
        if names is not None:
            status = {k: v for k, v in status.items() if k in names}
        c = Counter(status.values())
        if not modules and len(status) == c["not run"]:
            continue                        # nothing of it run (or no mutants): left out
        total += c
        rows.append(_row(module, c))
    if len(rows) > 1:
        rows.append(_row("total", total))
    return rows


def _row(name, counts):
    """One row of :func:`score` from a Counter of statuses."""
    c = counts
    run = sum(c.values()) - c["not run"] - c["no tests"]
    caught = c["killed"] + c["timeout"]
    return (name, sum(c.values()), run, c["killed"], c["timeout"], c["survived"],
            c["no tests"], caught / run if run else None, wilson(caught, run))


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m tests.mutation", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    s = sub.add_parser("sample", help="print N random mutant names of each module")
    s.add_argument("n", type=int)
    s.add_argument("modules", nargs="+")
    s.add_argument("--seed", type=int, default=15)
    r = sub.add_parser("score", help="the score per module (of a sample with --names)")
    r.add_argument("modules", nargs="*")
    r.add_argument("--names", type=Path, help="a file of mutant names, one per line")
    args = parser.parse_args(argv)
    if args.command == "sample":
        print("\n".join(sample(args.modules, args.n, args.seed)))
        return 0
    names = set(args.names.read_text().split()) if args.names else None
    print("| module | mutants | run | killed | timeout | survived | no tests | score | 95 % |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for module, n, run, killed, timeout, survived, none, sc, (lo, hi) in score(
            args.modules, names):
        text = "-" if sc is None else f"{100 * sc:.1f} %"
        print(f"| {module if module == 'total' else f'`{module}`'} | {n} | {run} | {killed} | {timeout} | {survived} | {none} | "
              f"{text} | {100 * lo:.0f}-{100 * hi:.0f} % |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
