"""The reproduction report: each thesis simulation's claim beside what we measure.

``idapbc report`` runs every shipped scenario whose ``[claim]`` has a rule
(``cosim/scenarios/simN.toml``, in the language of :mod:`cosim.studies.claims`), judges it
from the measured metrics, and writes ``docs/reproduction.md`` with the figures copied to
``docs/figures/``. The analysis quantities a rule may name (:data:`ANALYSIS`) are defined
here; the report's fixed text is ``report_text.toml`` beside this module.
"""
import csv
from dataclasses import replace
from datetime import date
from pathlib import Path
import shutil
import tomllib

from cosim import scenarios
from cosim.core.metrics import METRICS
from cosim.fmus.build import DEFAULT_DIR, default_fmus
from cosim.running import parts as run_parts
from cosim.running.runner import run_scenario
from cosim.studies import claims
from cosim.studies import parts as study_parts
from cosim.studies.certificate import Energy
from cosim.studies.claims import (NOT, NOT_JUDGED, PARTLY, REPRODUCED, VERDICTS, Quantity,
                                  source_name)
from fmu_src.adaptive_law import U_IDA
from fmu_src.contract import NAME_THETA_HAT

#: The report's fixed text: ``title``, ``intro`` paragraphs, ``references``.
TEXT = tomllib.loads(Path(__file__).with_name("report_text.toml").read_text(encoding="utf-8"))


# -- analysis quantities ---------------------------------------------------------------------
def energy_budget(scenario):
    """Lyapunov budget of the adaptive loop and the depth of the well of Hd [J].

    ``W(0) - W_min = Hd(x0) - Hd(x*) + (theta_hat(0) - theta)^2 / (2K)`` (docs/design.md
    section 5); the certificate ``W' = -Kv yd^2`` keeps the state inside the well only while
    this budget is below its depth ``Hd(rim) - Hd(x*)`` (for the IWIP
    ``Vd(pi, z = 0) - Vd(0) = -2a``). Hd is the controller's own
    (:class:`cosim.studies.certificate.Energy`).

    Parameters
    ----------
    scenario : cosim.scenarios.Scenario

    Returns
    -------
    dict
        ``state`` (``Hd(x0) - Hd(x*)``), ``parameter`` (the estimate's term), ``total``,
        ``well`` (NaN when the loop has no rim), all in J.
    """

    loop = scenario.loop
    E = Energy(scenario)
    theta = loop.true_theta(scenario, E.fmus) or 0.0
    state = E(E.x0)
    param = (E.law.theta_hat - theta) ** 2 / (2 * E.law.K)
    rim = study_parts.analysis(loop).rim
    well = (E(rim(loop.values(scenario, "adaptive", E.fmus))) if rim is not None
            else float("nan"))
    return {"state": state, "parameter": param, "total": state + param, "well": well}


def stalled_estimate(scenario):
    """The estimate ``theta_hat*`` at which the adaptive law stalls the wheel.

    At ``theta_hat*`` the torque ``u_ida - Phi theta_hat`` vanishes at every
    ``(q1*, q2, p = 0)``, so every wheel angle is an equilibrium (``-Kp / (N1 N3)`` for the
    IWIP's inertia regressor). Both terms are linear in q2 there: the quotient of their slopes
    (unit differences) is exact to rounding.

    Parameters
    ----------
    scenario : cosim.scenarios.Scenario

    Returns
    -------
    float
    """
    law = run_parts.model(scenario.loop, scenario, "adaptive", default_fmus(scenario.loop))[0]
    x = list(run_parts.target_state(scenario.loop))
    slope = []
    for f in (lambda y: law.model.law(0.0, *y)[U_IDA], lambda y: law._phi(0.0, *y)):
        moved = list(x)
        moved[1] += 1.0
        slope.append(f(moved) - f(x))
    return slope[0] / slope[1]


#: Analysis quantities a rule or template may name (``budget.total``, ``sim5:stalled``).
ANALYSIS = {
    "budget": Quantity(energy_budget, ("state", "parameter", "total", "well"),
                       "energy budget W(0) - W_min of the adaptive loop and the well depth [J]"),
    "stalled": Quantity(stalled_estimate, (),
                        "theta_hat* (-Kp/(N1 N3) for the IWIP), where the inertia regressor "
                        "stalls q2"),
}


def claim_rule(scenario, known=None):
    """:func:`cosim.studies.claims.claim_rule` with the quantities of :data:`ANALYSIS`."""
    return claims.claim_rule(scenario, known, ANALYSIS)


def judge_scenario(scenario, metrics, others=None, known=None):
    """:func:`cosim.studies.claims.judge_scenario` with the quantities of :data:`ANALYSIS`."""
    return claims.judge_scenario(scenario, metrics, others, known, ANALYSIS)


#: How the report words the verdict of a ``[law_claim]`` (a claim of our own law).
LAW_VERDICTS = {REPRODUCED: "holds", PARTLY: "partly", NOT: "fails"}


def judge_law(scenario, metrics, others=None, known=None):
    """The judgement of a scenario's ``[law_claim]`` (the claim of the inertia-estimating
    run, in the language of ``[claim]``), or None when it has no rule."""
    if not scenario.law_claim.get("reproduced") or set(scenario.runs) - set(metrics):
        return None                      # no rule, or the scenario's runs were not all run
    return judge_scenario(replace(scenario, claim=scenario.law_claim), metrics, others, known)


def run_extras(path):
    """The :data:`cosim.studies.claims.RUN_EXTRAS` of a run from its CSV (``{}`` when the
    file or a column is missing): the last row's velocities, the range of theta_hat."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        theta = [float(r[NAME_THETA_HAT]) for r in rows]
        last = rows[-1]
        return {"final_abs_dq1": abs(float(last["dq1"])),
                "final_abs_dq2": abs(float(last["dq2"])),
                "theta_hat_min": min(theta), "theta_hat_max": max(theta)}
    except (OSError, KeyError, IndexError, ValueError):
        return {}


# -- orchestration ------------------------------------------------------------------------------
def run_references(scenario, out_dir="results", fmu_dir=DEFAULT_DIR, others=None,
                   show_progress=True, fmi=2):
    """The metrics of the scenarios a scenario's rule compares with, running the missing ones.

    Parameters
    ----------
    scenario : cosim.scenarios.Scenario
    out_dir, fmu_dir, show_progress, fmi
        As for :func:`cosim.running.runner.run_scenario`.
    others : dict, optional
        ``{scenario name: {run: metrics}}`` already at hand.

    Returns
    -------
    dict
        ``others`` completed: ``{scenario name: {run: metrics}}``.
    """
    others = dict(others or {})
    rule = claim_rule(scenario)
    for name in sorted(rule.references - set(others)) if rule else ():
        out = run_scenario(scenarios.load(name), out_dir, fmu_dir=fmu_dir,
                           show_progress=show_progress, fmi=fmi)
        others[name] = out["metrics"]
    return others


def verdict_line(scenario, metrics, out_dir="results", fmu_dir=DEFAULT_DIR, others=None,
                 fmi=2):
    """The verdict of a scenario just run, as one line.

    Runs the scenarios the rule compares with when their metrics are not in ``others``
    (arguments as for :func:`run_references`).

    Returns
    -------
    str or None
        ``"claim: VERDICT. finding"``, or None when the claim has no rule.
    """
    if claim_rule(scenario) is None:
        return None
    others = run_references(scenario, out_dir, fmu_dir, others, fmi=fmi)
    j = judge_scenario(scenario, metrics, others)
    return f"claim: {j.verdict}." + (f" {j.finding}" if j.finding else "")


def _has_rule(name):
    """True for a shipped scenario whose claim has a rule (False if it cannot be loaded
    here, e.g. a described system without sympy installed)."""
    try:
        return claim_rule(scenarios.load(name)) is not None
    except scenarios.ScenarioError:
        return False


def run_all(out_dir="results", fmu_dir=DEFAULT_DIR, names=None, show_progress=True):
    """Run the scenarios and those their rules compare with; every rule is checked first.

    Parameters
    ----------
    out_dir, fmu_dir, show_progress
        As for :func:`cosim.running.runner.run_scenario`.
    names : list of str, optional
        Scenario names or files; by default every shipped scenario whose claim has a rule
        (the thesis' simulations).

    Returns
    -------
    M, S, summaries : dict
        Keyed by scenario name: ``M[name][run]`` metrics, ``S[name]`` the scenario,
        ``summaries[name]`` what :func:`run_scenario` returned without the time series. A
        scenario run only because a requested one's rule compares with it (``--only sim6``
        runs sim1) has ``summaries[name]["reference"] = True``; the report lists only the
        requested ones.
    """
    S, requested = {}, []
    for n in names or [n for n in scenarios.available() if _has_rule(n)]:
        s = scenarios.load(n)
        if s.name in S and S[s.name].source != s.source:
            raise scenarios.ScenarioError(f"two scenarios named {s.name!r}: "
                                          f"{S[s.name].source} and {s.source}")
        if s.name not in S:
            S[s.name] = s
            requested.append(s.name)
    references = []
    for name in requested:
        rule = claim_rule(S[name], S)
        for ref in sorted(rule.references) if rule else ():
            if ref not in S and ref not in references:
                references.append(ref)
    for ref in references:
        S[ref] = scenarios.load(ref)
    M, summaries = {}, {}
    for name in requested + references:
        out = run_scenario(S[name], out_dir, fmu_dir=fmu_dir, show_progress=show_progress)
        out.pop("results", None)                # keep the metrics, not the time series
        if S[name].law_claim.get("reproduced"):     # the law claim's metrics (not written)
            for run, mets in out["metrics"].items():
                out["metrics"][run] = {**mets, **run_extras(Path(out["dir"]) / f"{run}.csv")}
        out["reference"] = name not in requested
        M[name], summaries[name] = out["metrics"], out
    return M, S, summaries


# -- markdown ----------------------------------------------------------------------------------
def rule_text(scenario, judgement):
    """The "Rule." line: where the rule is and which of its conditions held."""
    if judgement.verdict == NOT_JUDGED:
        return (f"none: the [claim] of `{source_name(scenario)}` gives no `reproduced` "
                "conditions.")
    groups = []
    for group in ("reproduced", "partly"):
        conds = [f"`{text}` ({'holds' if ok else 'fails'})"
                 for g, text, ok in judgement.checks if g == group]
        if conds:
            groups.append(f"{group} if " + " and ".join(conds))
    return f"`{source_name(scenario)}` [claim]: " + "; else ".join(groups) + "."


def _law_rule(scenario, judgement):
    """:func:`rule_text` of a ``[law_claim]``, in its words (holds / partly)."""
    text = rule_text(scenario, judgement).replace("[claim]", "[law_claim]", 1)
    return text.replace("reproduced if ", "holds if ").replace("; else partly if ",
                                                                 "; else partly if ")


def _judged_lines(claim, judged, verdict, rule):
    """A claim's paragraphs in the report: the claim, what was measured, the verdict, why,
    a note, the rule (the empty ones left out)."""
    lines = [claim, ""]
    if judged.finding:
        lines += [f"**Measured.** {judged.finding}", ""]
    lines += [verdict, ""]
    if judged.why:
        lines += [f"**Why.** {judged.why}", ""]
    if judged.note:
        lines += [f"**Note.** {judged.note}", ""]
    return lines + [f"**Rule.** {rule}", ""]


def write_report(M, S, summaries, path="docs/reproduction.md"):
    """Write the markdown report and copy the figures to ``figures/`` beside it.

    Parameters
    ----------
    M, S, summaries : dict
        As returned by :func:`run_all`.
    path : str or Path
        The markdown file.

    Returns
    -------
    path : Path
    verdicts : dict
        ``{name: (verdict, finding)}`` of the scenarios listed (the requested ones).
    """
    path = Path(path)
    figdir = path.parent / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    listed = [n for n in M if not summaries.get(n, {}).get("reference")]
    extra = [n for n in M if n not in listed]
    judged = {n: judge_scenario(S[n], M[n], M, S) for n in listed}
    laws = {n: judge_law(S[n], M[n], M, S) for n in listed}
    lines = _summary_lines(listed, S, judged, laws)
    if extra:
        lines += [TEXT["references"].format(names=", ".join(extra)), ""]
    for n in listed:
        lines += _scenario_lines(S[n], judged[n], laws[n], M[n], summaries[n], figdir)
    path.write_text("\n".join(lines))
    return path, {n: (j.verdict, j.finding) for n, j in judged.items()}


def _summary_lines(listed, S, judged, laws):
    """The report's title, introduction, table of verdicts and their counts."""
    lines = [f"# {TEXT['title']}", ""]
    for paragraph in TEXT["intro"]:
        lines += [paragraph.format(date=date.today().isoformat()), ""]
    if any(laws.values()):
        lines += [TEXT["law_intro"], ""]
        lines += ["| sim | thesis | horizon [s] | verdict | inertia-estimating law |",
                  "| --- | --- | --- | --- | --- |"]
        for n in listed:
            law = LAW_VERDICTS[laws[n].verdict] if laws[n] else "-"
            lines.append(f"| {n} | {S[n].thesis} | {S[n].stop:g} | {judged[n].verdict} "
                         f"| {law} |")
    else:
        lines += ["| sim | thesis | horizon [s] | verdict |", "| --- | --- | --- | --- |"]
        for n in listed:
            lines.append(f"| {n} | {S[n].thesis} | {S[n].stop:g} | {judged[n].verdict} |")
    counts = {v: sum(1 for j in judged.values() if j.verdict == v)
              for v in (*VERDICTS, NOT_JUDGED)}
    lines += ["", f"{counts[REPRODUCED]} reproduced, {counts[PARTLY]} partly, "
              f"{counts[NOT]} not reproduced"
              + (f", {counts[NOT_JUDGED]} not judged" if counts[NOT_JUDGED] else "") + ".", ""]
    if any(laws.values()):
        held = sum(1 for j in laws.values() if j and j.verdict == REPRODUCED)
        lines += [f"The inertia-estimating law's own claim: holds in {held} of "
                  f"{sum(1 for j in laws.values() if j)}.", ""]
    return lines


def _scenario_lines(s, judged, law, metrics, summary, figdir):
    """One scenario's section: its claims and verdicts, the metrics of its runs (in the
    units its FMUs declare for the signals) and its figures, copied into ``figdir``."""
    thesis = f"**Thesis ({s.thesis}).**" if s.thesis else "**Claim.**"
    lines = [f"## {s.title or s.name}", ""]
    lines += _judged_lines(f"{thesis} {s.claim_text or '-'}", judged,
                           f"**Verdict: {judged.verdict}.**", rule_text(s, judged))
    if law:
        lines += _judged_lines(f"**The inertia-estimating law (run `estimating`).** "
                               f"{s.law_claim.get('text', '')}", law,
                               f"**Its claim {LAW_VERDICTS[law.verdict]}.**",
                               _law_rule(s, law))
    runs = list(metrics)
    units = summary.get("summary", {}).get("units", {})
    lines += ["| metric | " + " | ".join(runs) + " |", "| --- |" + " --- |" * len(runs)]
    for metric in (m for m in METRICS if m.label):
        cells = ["-" if metrics[r].get(metric.name) is None
                 else metric.fmt.format(metrics[r][metric.name]) for r in runs]
        lines.append(f"| {metric.row(units)} | " + " | ".join(cells) + " |")
    lines.append("")
    for fig in sorted(Path(summary["dir"]).glob("*.png")):
        shutil.copy2(fig, figdir / fig.name)
        lines += [f"![{fig.stem}](figures/{fig.name})", ""]
    return lines
