"""The claim language of a scenario's ``[claim]`` table: conditions on measured metrics.

A ``[claim]`` table::

    [claim]
    text = "What the thesis says."                  # a plain  claim = "..."  is this text
    reproduced = ["standard.verdict == 'converged'",
                  "adaptive.settling_time < standard.settling_time"]
    partly = ["adaptive.verdict == 'converged'"]    # optional
    finding = "adaptive settles in {adaptive.settling_time:.3g} s."   # the "Measured." text
    why = "What we could establish."                # optional, shown unless reproduced
    note = "Seen also in docs/x.md."                # optional, shown whatever the verdict

Verdict: every ``reproduced`` condition holds -> reproduced; else, if ``partly`` is given and
every one of its conditions holds -> partly; else not reproduced. A claim without
``reproduced`` is not judged. ``finding`` may also be a table by verdict
(``reproduced = "..."``, ``partly = "..."``, ``"not reproduced" = "..."``).

Conditions are parsed by :mod:`cosim.studies.conditions` (its grammar) and type-checked
here, never evaluated as Python; a ``QUANTITY`` is a :class:`Quantity`. ``RUN`` is one of
the scenario's runs (``standard``, ``adaptive``); ``SCENARIO:`` names another scenario
(``sim1:standard.overshoot``), whose metrics the judge must be given. A metric that is None (never settled, never fell) compares as +infinity. Templates
(``finding``, ``why``, ``note``) put the same references in braces with an optional format
spec: ``{standard.settling_time:.3g}``, ``{sim7:adaptive.iae_q1:.3g}``, ``{budget.total:.3g}``;
None prints as ``-``. The quantities a rule may name are given by the caller
(``quantities``: name -> :class:`Quantity`).
"""
from dataclasses import dataclass
import math
from pathlib import Path
import re

from cosim import scenarios
from cosim.core.metrics import METRICS
from cosim.studies.conditions import (OPS, REF, Abs, Comparison, Condition, Const, Ref, Scale,
                                     parse_condition, parse_ref)

REPRODUCED, PARTLY, NOT = "reproduced", "partly", "not reproduced"
NOT_JUDGED = "not judged"
VERDICTS = (REPRODUCED, PARTLY, NOT)
_ROOT = Path(__file__).resolve().parents[2]


class ClaimError(scenarios.ScenarioError):
    """A ``[claim]`` rule that cannot be read or evaluated; names the file and condition."""


@dataclass(frozen=True)
class Quantity:
    """A number (or a dict of numbers, ``keys``) computed from a scenario, not from a run."""

    compute: object
    keys: tuple = ()
    doc: str = ""


#: Metrics of a run beyond :data:`METRICS` that the report reads from the run's CSV (its rows
#: every output interval) for the rules of a ``[law_claim]``: ``{name: description}``; None
#: (+infinity) for a run whose CSV lacks them.
RUN_EXTRAS = {
    "final_abs_dq1": "|qdot1| at the end [rad/s]",
    "final_abs_dq2": "|qdot2| at the end [rad/s]",
    "theta_hat_min": "smallest theta_hat over the recorded rows",
    "theta_hat_max": "largest theta_hat over the recorded rows",
}


def metric_names():
    """``(names, text names)`` of the metrics a rule may name (:data:`METRICS`; a rule may
    also name :data:`RUN_EXTRAS`)."""
    return (frozenset(m.name for m in METRICS),
            frozenset(m.name for m in METRICS if m.text))


# -- templates ----------------------------------------------------------------------------------
_FIELD = re.compile(r"\{\{|\}\}|\{([^{}]*)\}|[{}]")


def _split_field(content, owner, quantities):
    """``(reference text, format spec)`` of a template field's content."""
    parts = content.strip().split(":")
    head = parts[0].partition(".")[0]
    if head in owner.runs or head in quantities or len(parts) == 1 \
            or not re.match(r"[A-Za-z_]", parts[1]):
        return parts[0], ":".join(parts[1:])
    return f"{parts[0]}:{parts[1]}", ":".join(parts[2:])


def _parse_template(text, owner, quantities, fail):
    """``[str | (Ref, spec)]`` of a template."""
    out, pos = [], 0
    for m in _FIELD.finditer(text):
        out.append(text[pos:m.start()])
        pos = m.end()
        tok = m.group(0)
        if tok in ("{{", "}}"):
            out.append(tok[0])
            continue
        if m.group(1) is None:
            fail(f"unbalanced {tok!r} (write {tok * 2} for a literal brace)")
        ref_text, spec = _split_field(m.group(1), owner, quantities)
        if not REF.fullmatch(ref_text.strip()) or ref_text.strip() in ("or", "abs"):
            fail(f"{{{m.group(1)}}} is not a reference (RUN.METRIC, SCENARIO:RUN.METRIC or "
                 f"a quantity: {', '.join(_quantity_names(quantities))})")
        ref = parse_ref(ref_text.strip())
        for probe in (0.5, "x"):
            try:
                format(probe, spec)
                break
            except (ValueError, TypeError):
                continue
        else:
            fail(f"{{{m.group(1)}}}: bad format spec {spec!r}")
        out.append((ref, spec))
    out.append(text[pos:])
    return [p for p in out if p != ""]


# -- the rule of a scenario -------------------------------------------------------------------
@dataclass(frozen=True)
class Rule:
    """A scenario's parsed and checked ``[claim]`` rule."""

    source: str                 # the scenario file as shown in the report
    reproduced: tuple           # Conditions
    partly: tuple
    finding: dict               # verdict -> parsed template
    why: list
    references: frozenset       # other scenarios whose run metrics the rule needs
    note: list = ()             # shown whatever the verdict


@dataclass(frozen=True)
class Judgement:
    """A judged claim: ``checks`` are ``(group, condition text, holds)``."""

    verdict: str
    finding: str = ""
    why: str = ""
    checks: tuple = ()
    note: str = ""


def source_name(scenario):
    """The scenario's file relative to the repository, or as given when outside it."""
    if not scenario.source:
        return scenario.name
    try:
        return Path(scenario.source).resolve().relative_to(_ROOT).as_posix()
    except ValueError:
        return str(scenario.source)


def _where(scenario):
    return scenario.source or scenario.name


def _lookup(name, owner, known, cache):
    if name in ("", owner.name):
        return owner
    if name in (known or {}):
        return known[name]
    if name not in cache:
        cache[name] = scenarios.load(name)
    return cache[name]


def _check_ref(ref, owner, known, cache, quantities, fail):
    """``ref`` with its kind and static type (``"number"``/``"text"``); fails naming it."""
    try:
        target = _lookup(ref.scenario, owner, known, cache)
    except scenarios.ScenarioError as err:
        fail(f"{ref}: unknown scenario {ref.scenario!r} ({err})")
    names, text = metric_names()
    names = names | frozenset(RUN_EXTRAS)
    if ref.head in target.runs:
        if not ref.key or "." in ref.key:
            fail(f"{ref}: write {ref.head}.METRIC (one metric)")
        if ref.key not in names:
            fail(f"{ref}: unknown metric {ref.key!r} (known: {', '.join(sorted(names))})")
        return Ref(ref.scenario, ref.head, ref.key, "metric"), \
            "text" if ref.key in text else "number"
    if ref.head in quantities:
        q = quantities[ref.head]
        if (ref.key or q.keys) and ref.key not in q.keys:
            fail(f"{ref}: write " + (" or ".join(f"{ref.head}.{k}" for k in q.keys)
                                     if q.keys else ref.head))
        return Ref(ref.scenario, ref.head, ref.key, "analysis"), "number"
    loop_runs = set(owner.loop.runs)
    if ref.head in loop_runs:
        fail(f"{ref}: run {ref.head!r} is not among {target.name}'s runs "
             f"({', '.join(target.runs)})")
    fail(f"{ref}: unknown run or quantity {ref.head!r} (runs: {', '.join(target.runs)}; "
         f"quantities: {', '.join(_quantity_names(quantities))})")


def _quantity_names(quantities):
    return [f"{n}.{k}" if k else n for n, q in quantities.items() for k in (q.keys or ("",))]


def _check_term(term, owner, known, cache, quantities, fail):
    """``(checked term, type)``."""
    if isinstance(term, Const):
        return term, "text" if isinstance(term.value, str) else "number"
    if isinstance(term, Ref):
        return _check_ref(term, owner, known, cache, quantities, fail)
    inner, typ = _check_term(term.term, owner, known, cache, quantities, fail)
    if typ != "number":
        fail(f"{'abs()' if isinstance(term, Abs) else 'a factor'} needs a number, not text")
    return (Abs(inner) if isinstance(term, Abs) else Scale(term.factor, inner)), "number"


def _check_condition(cond, owner, known, cache, quantities, fail):
    alts = []
    for c in cond.alternatives:
        left, lt = _check_term(c.left, owner, known, cache, quantities, fail)
        right, rt = _check_term(c.right, owner, known, cache, quantities, fail)
        if lt != rt:
            fail(f"compares {lt} with {rt}")
        if lt == "text" and c.op not in ("==", "!="):
            fail(f"text can only be compared with == or !=, not {c.op}")
        alts.append(Comparison(left, c.op, right, lt))
    return Condition(cond.text, tuple(alts))


def claim_rule(scenario, known=None, quantities=None):
    """The checked rule of a scenario's ``[claim]``.

    Parameters
    ----------
    scenario : cosim.scenarios.Scenario
    known : dict, optional
        Scenarios by name, to look references up in (others are loaded).
    quantities : dict, optional
        ``{name: Quantity}`` the rule may name (none by default).

    Returns
    -------
    Rule or None
        None if the claim has no ``reproduced`` conditions.

    Raises
    ------
    ClaimError
        Naming the file and the condition or template at fault.
    """
    claim, quantities = scenario.claim, quantities or {}
    if not claim.get("reproduced"):
        return None
    where, cache = _where(scenario), {}

    def checked(group, text):
        def fail(msg):
            raise ClaimError(f"{where}: [claim] {group} {text!r}: {msg}")
        if not isinstance(text, str):
            fail("must be a text")
        return _check_condition(parse_condition(text, fail), scenario, known, cache,
                                quantities, fail)

    def template(label, text):
        def fail(msg):
            raise ClaimError(f"{where}: [claim] {label}: {msg}")
        parts = _parse_template(text, scenario, quantities, fail)
        return [p if isinstance(p, str) else
                (_check_ref(p[0], scenario, known, cache, quantities, fail)[0], p[1])
                for p in parts]

    reproduced = tuple(checked("reproduced", c) for c in claim["reproduced"])
    partly = tuple(checked("partly", c) for c in claim.get("partly", ()))
    finding = _finding(claim.get("finding", ""), bool(partly), where, template)
    why = template("why", claim.get("why", ""))
    note = template("note", claim.get("note", ""))
    refs = _other_scenarios(reproduced + partly, [*finding.values(), why, note])
    return Rule(source_name(scenario), reproduced, partly, finding, why,
                frozenset(refs - {"", scenario.name}), note)


def _finding(finding, partly, where, template):
    """``{verdict: template parts}`` of the claim's ``finding``: one text for every verdict,
    or a table that has a text for each verdict the claim can reach (``partly`` when it has
    ``partly`` conditions)."""
    if isinstance(finding, str):
        return dict.fromkeys(VERDICTS, template("finding", finding))
    need = {REPRODUCED, NOT} | ({PARTLY} if partly else set())
    if need - set(finding):
        raise ClaimError(f"{where}: [claim.finding] has no text for "
                         f"{', '.join(sorted(need - set(finding)))}")
    return {v: template(f"finding.{v}", t) for v, t in finding.items()}


def _other_scenarios(conditions, templates):
    """The scenarios whose metrics the ``conditions`` and the ``templates`` (their parts)
    name ("" for the claim's own scenario)."""
    refs = set()
    for cond in conditions:
        refs |= {r.scenario for r in cond.refs() if r.kind == "metric"}
    for parts in templates:
        refs |= {p[0].scenario for p in parts if not isinstance(p, str)
                 and p[0].kind == "metric"}
    return refs


# -- evaluation ---------------------------------------------------------------------------------
class _Values:
    """Looks references up: this scenario's metrics, other scenarios' metrics, quantities."""

    def __init__(self, scenario, metrics, others, known, quantities):
        self.scenario, self.metrics = scenario, metrics
        self.others, self.known, self.quantities = others or {}, known or {}, quantities
        self.cache, self.computed = {}, {}

    def get(self, ref):
        name = ref.scenario or self.scenario.name
        if ref.kind == "analysis":
            key = (name, ref.head)
            if key not in self.computed:
                target = _lookup(ref.scenario, self.scenario, self.known, self.cache)
                self.computed[key] = self.quantities[ref.head].compute(target)
            value = self.computed[key]
            return value[ref.key] if ref.key else value
        mets = self.metrics if name == self.scenario.name else self.others.get(name)
        if mets is None:
            raise ClaimError(f"{_where(self.scenario)}: [claim] needs the metrics of "
                             f"{name} ({ref}); run it too (report.run_all does)")
        if ref.head not in mets:
            raise ClaimError(f"{_where(self.scenario)}: [claim] {ref}: no {ref.head!r} run "
                             f"in the metrics of {name} (have {', '.join(mets) or 'none'})")
        return mets[ref.head].get(ref.key)

    def term(self, term, typ):
        if isinstance(term, Const):
            return term.value
        if isinstance(term, Ref):
            v = self.get(term)
            if v is None:
                return "" if typ == "text" else math.inf
            return v
        v = self.term(term.term, "number")
        return abs(v) if isinstance(term, Abs) else term.factor * v

    def holds(self, cond):
        for c in cond.alternatives:
            if OPS[c.op](self.term(c.left, c.type), self.term(c.right, c.type)):
                return True
        return False

    def render(self, parts):
        out = []
        for p in parts:
            if isinstance(p, str):
                out.append(p)
                continue
            ref, spec = p
            v = self.get(ref)
            if v is None:
                out.append("-")
                continue
            try:
                out.append(format(v, spec))
            except (ValueError, TypeError) as err:
                raise ClaimError(f"{_where(self.scenario)}: [claim] {{{ref}:{spec}}}: cannot "
                                 f"format {v!r}: {err}") from None
        return "".join(out)


def judge_scenario(scenario, metrics, others=None, known=None, quantities=None):
    """Judge a scenario's claim from its measured metrics.

    Parameters
    ----------
    scenario : cosim.scenarios.Scenario
    metrics : dict
        ``{run: metrics}`` of the scenario.
    others : dict, optional
        ``{scenario name: {run: metrics}}`` of the scenarios the rule compares with.
    known : dict, optional
        Scenarios by name (others are loaded).
    quantities : dict, optional
        ``{name: Quantity}`` the rule may name (none by default).

    Returns
    -------
    Judgement
        ``not judged`` when the claim has no ``reproduced`` conditions.
    """
    quantities = quantities or {}
    rule = claim_rule(scenario, known, quantities)
    if rule is None:
        return Judgement(NOT_JUDGED)
    values = _Values(scenario, metrics, others, known, quantities)
    missing = sorted(rule.references - set(values.others))
    if missing:
        raise ClaimError(f"{_where(scenario)}: [claim] compares with {', '.join(missing)}, "
                         "whose metrics were not given; run them too (report.run_all does)")
    checks = [(group, c.text, values.holds(c))
              for group, conds in (("reproduced", rule.reproduced), ("partly", rule.partly))
              for c in conds]
    if all(ok for g, _, ok in checks if g == "reproduced"):
        verdict = REPRODUCED
    elif rule.partly and all(ok for g, _, ok in checks if g == "partly"):
        verdict = PARTLY
    else:
        verdict = NOT
    finding = values.render(rule.finding[verdict]) if verdict in rule.finding else ""
    why = values.render(rule.why) if verdict != REPRODUCED else ""
    note = values.render(rule.note) if rule.note else ""
    return Judgement(verdict, finding, why, tuple(checks), note)
