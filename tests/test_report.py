"""The reproduction report's claim rules: the condition parser, each shipped scenario's rule on
synthetic metrics, cross-references between scenarios (``idapbc report --only sim6``), and a
user's own claim. Nothing here simulates: runs are synthetic metrics dicts, and the runner is
replaced where the report would run scenarios."""
from pathlib import Path

import numpy as np
import pytest

from cosim import cli
from cosim.studies import claims, report
from cosim import scenarios
from cosim.core import metrics as metrics_mod
from cosim.studies.claims import NOT, NOT_JUDGED, PARTLY, REPRODUCED, ClaimError

SHIPPED_REFERENCES = {"sim6": {"sim1"}, "sim8": {"sim7"}, "sim9": {"sim7"}, "sim11": {"sim6"}}


def run(**kw):
    """A complete metrics dict of one run (a converged one unless told otherwise)."""
    m = {"status": "ok", "duration": 60.0, "samples": 60001, "fallen_at": None,
         "settling_time": 5.0, "overshoot": 20.0, "peak_u": 1.34, "int_u2": 0.1,
         "iae_q1": 0.1, "final_theta_hat": 0.0, "theta_true": None, "theta_error": None,
         "ultimate_bound_q1": 1e-9, "final_q2": 0.0, "max_abs_q1": 0.2, "tail_growth": None,
         "verdict": "converged", "state_settling_time": 6.0, "settling_time_q2": 6.0,
         "overshoot_q2": None, "coordinates": {}}
    m.update(kw)
    return m


def test_the_synthetic_run_has_every_metric_the_rules_know():
    names, text = claims.metric_names()
    assert set(run()) | {"message"} == names
    t = np.linspace(0.0, 1.0, 11)
    rec = np.zeros(len(t), dtype=[(n, float) for n in ("time", "q1", "q2", "u", "theta_hat")])
    rec["time"], rec["q1"] = t, 0.1 * (1.0 - t)
    assert set(metrics_mod.compute(rec, theta_true=0.0)) | {"message"} == names
    assert {"verdict", "status", "message"} <= text and "settling_time" not in text


def user(claim, name="mine", source="mine.toml"):
    """A user's scenario with ``claim`` (the [claim] table or a plain text)."""
    return scenarios.from_dict({"name": name, "claim": claim}, source=source)


def verdict(conditions, standard=None, adaptive=None, partly=None, others=None):
    claim = {"text": "t", "reproduced": list(conditions)}
    if partly is not None:
        claim["partly"] = list(partly)
    metrics = {"standard": standard or run(), "adaptive": adaptive or run()}
    return report.judge_scenario(user(claim), metrics, others).verdict


# -- the parser -------------------------------------------------------------------------------
@pytest.mark.parametrize("op, holds", [("<", [True, False, False]), ("<=", [True, True, False]),
                                       (">", [False, False, True]),
                                       (">=", [False, True, True]),
                                       ("==", [False, True, False]),
                                       ("!=", [True, False, True])])
def test_each_operator(op, holds):
    got = [verdict([f"adaptive.settling_time {op} standard.settling_time"],
                   standard=run(settling_time=5.0), adaptive=run(settling_time=a)) == REPRODUCED
           for a in (4.0, 5.0, 6.0)]
    assert got == holds


def test_numbers_and_texts_as_terms():
    assert verdict(["adaptive.settling_time < 5.5", "2e-1 == adaptive.max_abs_q1",
                    "adaptive.final_q2 > -1"]) == REPRODUCED
    assert verdict(["standard.verdict == 'converged'", 'adaptive.verdict != "bounded"']) \
        == REPRODUCED
    assert verdict(["standard.verdict == 'bounded'"]) == NOT


def test_none_compares_as_infinity():
    never = run(settling_time=None)
    assert verdict(["adaptive.settling_time > 1e300"], adaptive=never) == REPRODUCED
    assert verdict(["adaptive.settling_time < 1e300"], adaptive=never) == NOT
    # never settled is not faster than anything, and anything settled is faster than never
    assert verdict(["adaptive.settling_time < standard.settling_time"], adaptive=never) == NOT
    assert verdict(["adaptive.settling_time < standard.settling_time"],
                   standard=never) == REPRODUCED
    assert verdict(["adaptive.settling_time >= standard.settling_time"], standard=never,
                   adaptive=never) == REPRODUCED
    assert verdict(["abs(adaptive.theta_error) < 0.01"]) == NOT        # theta_error None


def test_abs_and_factor():
    assert verdict(["abs(adaptive.theta_error) < 0.01"],
                   adaptive=run(theta_error=-0.005)) == REPRODUCED
    assert verdict(["abs(adaptive.theta_error) < 0.01"], adaptive=run(theta_error=-0.02)) == NOT
    assert verdict(["adaptive.peak_u > 1.2 * standard.peak_u"],
                   adaptive=run(peak_u=1.7)) == REPRODUCED
    assert verdict(["adaptive.peak_u > 1.2 * standard.peak_u"], adaptive=run(peak_u=1.5)) == NOT
    assert verdict(["abs(-2 * adaptive.final_q2) >= 3"], adaptive=run(final_q2=1.5)) \
        == REPRODUCED


def test_or_holds_if_any_comparison_holds():
    cond = "adaptive.settling_time < 1 or adaptive.peak_u > 2"
    assert verdict([cond], adaptive=run(settling_time=0.5, peak_u=1.0)) == REPRODUCED
    assert verdict([cond], adaptive=run(settling_time=5.0, peak_u=3.0)) == REPRODUCED
    assert verdict([cond], adaptive=run(settling_time=5.0, peak_u=1.0)) == NOT


def test_partly_only_when_all_partly_conditions_hold():
    conds, partly = ["adaptive.settling_time < 1"], ["adaptive.peak_u < 2", "adaptive.iae_q1 < 1"]
    assert verdict(conds, adaptive=run(settling_time=0.5), partly=partly) == REPRODUCED
    assert verdict(conds, partly=partly) == PARTLY
    assert verdict(conds, adaptive=run(iae_q1=5.0), partly=partly) == NOT
    assert verdict(conds) == NOT                                        # no partly given


def test_cross_reference_to_another_scenario():
    cond = ["standard.overshoot < sim1:standard.overshoot"]
    s = user({"text": "t", "reproduced": cond})
    assert report.claim_rule(s).references == {"sim1"}
    mets = {"standard": run(overshoot=21.8), "adaptive": run()}
    sim1 = {"standard": run(overshoot=29.7), "adaptive": run(overshoot=29.7)}
    assert report.judge_scenario(s, mets, {"sim1": sim1}).verdict == REPRODUCED
    sim1["standard"]["overshoot"] = 10.0
    assert report.judge_scenario(s, mets, {"sim1": sim1}).verdict == NOT
    with pytest.raises(ClaimError, match=r"mine\.toml.*compares with sim1"):
        report.judge_scenario(s, mets)


@pytest.mark.parametrize("condition, culprit", [
    ("adaptive.settle < 3", "unknown metric 'settle'"),
    ("fast.settling_time < 3", "unknown run or quantity 'fast'"),
    ("settling_time < 3", "unknown run or quantity 'settling_time'"),
    ("adaptive < 3", "write adaptive.METRIC"),
    ("simX:standard.overshoot < 3", "unknown scenario 'simX'"),
    ("sim1:standard.bogus < 3", "unknown metric 'bogus'"),
    ("budget.nope < 3", "budget.state or budget.parameter"),
    ("adaptive.settling_time <", "ends too early"),
    ("adaptive.settling_time 5", "expected one of"),
    ("adaptive.settling_time < 5 < 6", "unexpected '<'"),
    ("adaptive.settling_time < 5 and adaptive.peak_u < 2", "unexpected 'and'"),
    ("adaptive.verdict < 'converged'", "text can only be compared with == or !="),
    ("adaptive.verdict == 3", "compares text with number"),
    ("abs(adaptive.verdict) == 3", "abs() needs a number"),
    ("abs(adaptive.peak_u < 3", "abs( without its closing )"),
    ("__import__('os').system('true') == 0", "cannot read"),
    ("adaptive.peak_u + 1 > 2", "cannot read '+ 1 > 2'"),
])
def test_errors_name_the_file_the_condition_and_the_culprit(condition, culprit):
    s = user({"text": "t", "reproduced": ["adaptive.peak_u > 0", condition]})
    with pytest.raises(ClaimError) as err:
        report.claim_rule(s)
    msg = str(err.value)
    assert msg.startswith("mine.toml: [claim] reproduced ") and repr(condition) in msg
    assert culprit in msg


@pytest.mark.parametrize("template, culprit", [
    ("{adaptive.settle:.3g}", "unknown metric 'settle'"),
    ("{adaptive.peak_u:.3q}", "bad format spec '.3q'"),
    ("{bogus:.3g}", "unknown run or quantity 'bogus'"),
    ("{3}", "is not a reference"),
    ("peak {adaptive.peak_u", "unbalanced '{'"),
    ("{simX:adaptive.peak_u}", "unknown scenario 'simX'"),
])
def test_template_errors_name_the_file_and_the_field(template, culprit):
    s = user({"text": "t", "reproduced": ["adaptive.peak_u > 0"], "why": template})
    with pytest.raises(ClaimError, match=r"^mine\.toml: \[claim\] why: ") as err:
        report.claim_rule(s)
    assert culprit in str(err.value)


def test_templates_format_references_and_print_none_as_a_dash():
    s = user({"text": "t", "reproduced": ["adaptive.peak_u > 5"],
              "finding": "{adaptive.settling_time:.3g} s, {standard.verdict}, "
                         "{sim7:adaptive.iae_q1:.2f}, {{literal}}",
              "why": "peak {adaptive.peak_u:.2f}; fell at {adaptive.fallen_at:.1f}"})
    j = report.judge_scenario(s, {"standard": run(), "adaptive": run(settling_time=None)},
                              {"sim7": {"adaptive": run(iae_q1=1.704)}})
    assert j.verdict == NOT
    assert j.finding == "- s, converged, 1.70, {literal}"
    assert j.why == "peak 1.34; fell at -"
    assert j.checks == (("reproduced", "adaptive.peak_u > 5", False),)


def test_finding_by_verdict_must_cover_every_verdict_the_rule_can_give():
    claim = {"text": "t", "reproduced": ["adaptive.peak_u > 5"], "partly": ["adaptive.peak_u > 1"],
             "finding": {"reproduced": "r", "not reproduced": "n"}}
    with pytest.raises(ClaimError, match=r"mine\.toml: \[claim\.finding\] has no text for partly"):
        report.claim_rule(user(claim))
    claim["finding"]["partly"] = "p {adaptive.peak_u:.2f}"
    assert report.judge_scenario(user(claim), {"standard": run(), "adaptive": run()}).finding \
        == "p 1.34"


@pytest.mark.parametrize("claim, culprit", [
    ({"text": "t", "reproduced": ["adaptive.peak_u > 0"], "rule": "x"}, "unknown [claim] key"),
    ({"text": "t", "reproduced": []}, "reproduced must be a non-empty list"),
    ({"text": "t", "reproduced": [3]}, "reproduced must be a non-empty list"),
    ({"text": "t", "partly": ["adaptive.peak_u > 0"]}, "without reproduced"),
    ({"text": "t", "reproduced": ["adaptive.peak_u > 0"], "finding": {"maybe": "x"}},
     "(not maybe)"),
    ({"text": 3}, "text = 3 must be a text"),
    (3, "claim must be a text or a [claim] table"),
])
def test_malformed_claim_tables_are_refused_when_loaded(claim, culprit):
    with pytest.raises(scenarios.ScenarioError) as err:
        user(claim)
    assert str(err.value).startswith("mine.toml: ") and culprit in str(err.value)


def test_a_plain_claim_text_still_loads_and_is_not_judged():
    s = user("The adaptive law wins.")
    assert s.claim == {"text": "The adaptive law wins."}
    assert s.claim_text == "The adaptive law wins."
    assert report.claim_rule(s) is None
    assert report.judge_scenario(s, {"standard": run(), "adaptive": run()}).verdict == NOT_JUDGED


def test_a_users_toml_file_with_a_claim_is_judged(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('name = "mine"\n[plant]\nq1_0 = 0.1\n[claim]\ntext = "It converges."\n'
                    "reproduced = [\"adaptive.verdict == 'converged'\"]\n"
                    'finding = "adaptive {adaptive.verdict} in {adaptive.settling_time:.2g} s"\n')
    s = scenarios.load(str(path))
    j = report.judge_scenario(s, {"standard": run(verdict="bounded"), "adaptive": run()})
    assert (j.verdict, j.finding) == (REPRODUCED, "adaptive converged in 5 s")
    path.write_text(path.read_text().replace("adaptive.verdict ==", "adaptive.verdikt =="))
    with pytest.raises(ClaimError, match=rf"^{path}: \[claim\] reproduced .*'verdikt'"):
        report.claim_rule(scenarios.load(str(path)))


# -- the shipped scenarios' rules -------------------------------------------------------------
THESIS = [n for n in scenarios.available() if scenarios.load(n).system == "iwip"]


def test_every_shipped_scenario_has_a_claim_with_a_rule_that_parses():
    """Every thesis scenario (the other systems' scenarios carry no thesis claim)."""
    assert len(THESIS) == 11
    for name in THESIS:
        s = scenarios.load(name)
        rule = report.claim_rule(s)
        assert s.claim_text and rule is not None, name
        assert rule.source == f"cosim/scenarios/{name}.toml"
        assert rule.references == SHIPPED_REFERENCES.get(name, set()), name
        assert all(rule.finding.get(v) for v in (REPRODUCED, NOT)), name


@pytest.fixture
def fake_analysis(monkeypatch):
    """Analysis quantities without the FMUs' model descriptions: fixed numbers."""
    def budget(s):
        return {"state": 0.0344, "parameter": {"sim3": 0.0346, "sim4": 0.0695,
                                               "sim5": 9.62}.get(s.name, 0.0),
                "total": 1.0, "well": 2.865}
    monkeypatch.setitem(report.ANALYSIS, "budget",
                        report.Quantity(budget, report.ANALYSIS["budget"].keys))
    monkeypatch.setitem(report.ANALYSIS, "stalled", report.Quantity(lambda s: -22.906))


def ref(name, **runs):
    return {name: {r: run(**kw) for r, kw in runs.items()}}


SIM7 = ref("sim7", standard={"settling_time": 7.46}, adaptive={"settling_time": 56.2})
CASES = [
    # name, standard, adaptive, other scenarios, expected verdict
    ("sim1", {}, {}, {}, REPRODUCED),
    ("sim1", {"verdict": "bounded", "settling_time": None}, {}, {}, NOT),
    ("sim2", {"verdict": "bounded", "ultimate_bound_q1": 0.0994},
     {"theta_error": -1.15e-4}, {}, REPRODUCED),
    ("sim2", {"verdict": "bounded", "ultimate_bound_q1": 0.01}, {"theta_error": -1e-4}, {}, NOT),
    ("sim2", {"verdict": "bounded", "ultimate_bound_q1": 0.1}, {"theta_error": 0.05}, {}, NOT),
    ("sim2", {"verdict": "bounded", "ultimate_bound_q1": 0.1}, {"theta_error": -0.05}, {}, NOT),
    ("sim2", {"verdict": "diverged", "ultimate_bound_q1": 1.57}, {"theta_error": 1e-4}, {},
     NOT),                                                      # falls instead of oscillating
    ("sim3", {"settling_time": 10.3}, {"settling_time": 6.8}, {}, REPRODUCED),
    ("sim3", {"settling_time": 10.3}, {"settling_time": 12.0}, {}, PARTLY),
    ("sim3", {"settling_time": 6.8}, {"settling_time": 6.8}, {}, PARTLY),  # as fast: not faster
    ("sim3", {"verdict": "bounded"}, {"settling_time": 6.8}, {}, NOT),
    ("sim4", {"verdict": "bounded"}, {}, {}, REPRODUCED),
    ("sim4", {}, {}, {}, REPRODUCED),                           # standard converges too
    ("sim4", {"verdict": "diverged", "fallen_at": 48.2}, {}, {}, PARTLY),
    ("sim4", {"verdict": "diverged"}, {"verdict": "bounded"}, {}, NOT),
    ("sim5", {"verdict": "diverged", "fallen_at": 0.64}, {}, {}, REPRODUCED),
    ("sim5", {"verdict": "diverged", "fallen_at": 0.64},
     {"verdict": "diverged", "fallen_at": 0.67}, {}, NOT),
    ("sim5", {}, {}, {}, NOT),                                  # standard converges too
    ("sim5", {"verdict": "bounded"}, {}, {}, REPRODUCED),       # does not converge: enough
    ("sim6", {"settling_time": 3.6, "overshoot": 21.8}, {"settling_time": 3.06},
     ref("sim1", standard={"overshoot": 29.7}), REPRODUCED),
    ("sim6", {"settling_time": 3.6, "overshoot": 35.0}, {"settling_time": 3.06},
     ref("sim1", standard={"overshoot": 29.7}), PARTLY),       # not smoother than nominal
    ("sim6", {"settling_time": 3.6, "overshoot": 29.7}, {"settling_time": 3.06},
     ref("sim1", standard={"overshoot": 29.7}), PARTLY),       # as smooth: not smoother
    ("sim6", {"settling_time": 3.6, "overshoot": 21.8}, {"settling_time": 4.0},
     ref("sim1", standard={"overshoot": 29.7}), PARTLY),       # not faster
    ("sim6", {"verdict": "diverged"}, {"settling_time": 3.06},
     ref("sim1", standard={"overshoot": 29.7}), NOT),
    ("sim7", {"settling_time": 7.46, "overshoot": 69.9},
     {"settling_time": 5.0, "overshoot": 60.0}, {}, REPRODUCED),
    ("sim7", {"settling_time": 7.46, "overshoot": 69.9},
     {"settling_time": 56.2, "overshoot": 76.6}, {}, NOT),
    ("sim7", {"settling_time": 7.46, "overshoot": 69.9},
     {"settling_time": 5.0, "overshoot": 76.6}, {}, NOT),       # faster, more overshoot
    ("sim7", {"settling_time": 7.46, "overshoot": 69.9},
     {"settling_time": 5.0, "overshoot": 69.9}, {}, NOT),       # as much overshoot
    ("sim10", {"settling_time": 7.46, "overshoot": 69.9},
     {"settling_time": 7.46, "overshoot": 60.0}, {}, NOT),      # as fast: not faster
    ("sim10", {"settling_time": None, "overshoot": 69.9},
     {"settling_time": 50.0, "overshoot": 60.0}, {}, REPRODUCED),   # standard never settles
    ("sim10", {"settling_time": 7.46, "overshoot": 69.9},
     {"settling_time": 108.0, "overshoot": 95.4}, {}, NOT),
    ("sim8", {}, {"settling_time": 88.3}, SIM7, REPRODUCED),
    ("sim8", {}, {"settling_time": None}, SIM7, REPRODUCED),      # never settles: worse
    ("sim8", {}, {"settling_time": 56.2}, SIM7, REPRODUCED),      # as fast: not better
    ("sim8", {}, {"settling_time": None},
     ref("sim7", adaptive={"settling_time": None}), REPRODUCED),  # neither settles
    ("sim8", {}, {"settling_time": 40.0}, SIM7, NOT),
    ("sim8", {}, {"settling_time": 40.0}, ref("sim7", adaptive={"settling_time": None}), NOT),
    ("sim9", {"peak_u": 1.34}, {"settling_time": 14.0, "peak_u": 2.1}, SIM7, REPRODUCED),
    ("sim9", {"peak_u": 1.34}, {"settling_time": 14.0, "peak_u": 1.5}, SIM7, PARTLY),
    ("sim9", {"peak_u": 1.34}, {"settling_time": 80.0, "peak_u": 2.1}, SIM7, PARTLY),
    ("sim9", {"peak_u": 1.34}, {"settling_time": 80.0, "peak_u": 1.5}, SIM7, NOT),
    ("sim9", {"peak_u": 1.0}, {"settling_time": 56.2, "peak_u": 1.2}, SIM7, NOT),  # both equal
    ("sim9", {"peak_u": 1.0}, {"settling_time": 14.0, "peak_u": 1.2}, SIM7, PARTLY),  # 1.2 x
    ("sim11", {}, {"settling_time": 12.0},
     ref("sim6", adaptive={"settling_time": 3.06}), REPRODUCED),
    ("sim11", {}, {"settling_time": 3.06},
     ref("sim6", adaptive={"settling_time": 3.06}), REPRODUCED),   # as fast: not better
    ("sim11", {}, {"settling_time": 2.0}, ref("sim6", adaptive={"settling_time": 3.06}), NOT),
]


@pytest.mark.parametrize("name, standard, adaptive, others, expected", CASES,
                         ids=[f"{c[0]}-{c[4]}-{i}" for i, c in enumerate(CASES)])
def test_shipped_rule_on_synthetic_metrics(fake_analysis, name, standard, adaptive, others,
                                           expected):
    s = scenarios.load(name)
    j = report.judge_scenario(s, {"standard": run(**standard), "adaptive": run(**adaptive)},
                              others)
    assert j.verdict == expected
    assert j.finding and "{" not in j.finding
    assert (j.why == "") == (expected == REPRODUCED or not s.claim.get("why"))


def test_every_shipped_rule_can_give_reproduced_and_not_reproduced():
    seen = {}
    for name, *_, expected in CASES:
        seen.setdefault(name, set()).add(expected)
    assert set(seen) == set(THESIS)
    assert all({REPRODUCED, NOT} <= v for v in seen.values()), seen


def test_findings_and_explanations_carry_the_measured_numbers(fake_analysis):
    j = report.judge_scenario(scenarios.load("sim4"),
                              {"standard": run(verdict="diverged", fallen_at=48.21),
                               "adaptive": run(settling_time=7.12)})
    assert j.finding == ("adaptive converges (settles in 7.12 s); standard diverged: the "
                         "pendulum falls at t = 48.2 s, where the thesis saw it stay up within "
                         "its wider view.")
    assert "sim5: budget 1 J (9.62 J of it from theta_hat(0) - r2) against a well depth " \
           "-2a = 2.87 J" in j.why
    j = report.judge_scenario(scenarios.load("sim7"), {"standard": run(settling_time=7.46),
                                                       "adaptive": run(settling_time=56.2)})
    assert j.verdict == NOT and "theta_hat* = -Kp/(N1 N3) = -22.91," in j.why
    j = report.judge_scenario(scenarios.load("sim6"),
                              {"standard": run(overshoot=21.84), "adaptive": run()},
                              ref("sim1", standard={"overshoot": 29.71}))
    assert j.finding.endswith("Standard overshoot 21.8 % against 29.7 % for the nominal "
                              "plant (sim1).")


# -- cross-references: idapbc report --only sim6 ------------------------------------------------
SYNTHETIC = {
    "sim1": {"standard": run(overshoot=29.7), "adaptive": run(overshoot=29.7)},
    "sim6": {"standard": run(settling_time=3.6, overshoot=21.8),
             "adaptive": run(settling_time=3.06)},
    "sim7": SIM7["sim7"],
    "sim8": {"standard": run(), "adaptive": run(settling_time=88.3)},
}


@pytest.fixture
def fake_runner(monkeypatch, tmp_path):
    """cosim.studies.report.run_scenario replaced: synthetic metrics, no simulation; records names."""
    calls = []

    def run_scenario(scenario, out_dir="results", fmu_dir=None, show_progress=True, **kw):
        calls.append(scenario.name)
        return {"results": {}, "metrics": SYNTHETIC[scenario.name], "status": "ok",
                "dir": Path(tmp_path) / "runs" / scenario.name, "summary": {}}

    monkeypatch.setattr(report, "run_scenario", run_scenario)
    return calls


def test_run_all_runs_the_scenarios_a_rule_compares_with(fake_runner, tmp_path):
    M, S, summaries = report.run_all(tmp_path, names=["sim6"])
    assert fake_runner == ["sim6", "sim1"]
    assert list(M) == ["sim6", "sim1"] and set(S) == {"sim6", "sim1"}
    assert summaries["sim1"]["reference"] and not summaries["sim6"]["reference"]
    path, verdicts = report.write_report(M, S, summaries, tmp_path / "r.md")
    assert list(verdicts) == ["sim6"] and verdicts["sim6"][0] == REPRODUCED
    text = path.read_text()
    assert "## Simulation 6" in text and "## Simulation 1" not in text
    assert "| sim1 |" not in text and "references the rules compare with (not listed): sim1" \
        in text
    assert "29.7 % for the nominal plant (sim1)" in text


def test_a_reference_that_is_also_requested_runs_once_and_is_listed(fake_runner, tmp_path):
    M, S, summaries = report.run_all(tmp_path, names=["sim8", "sim7", "sim6", "sim1"])
    assert sorted(fake_runner) == ["sim1", "sim6", "sim7", "sim8"]
    assert not any(s["reference"] for s in summaries.values())
    _, verdicts = report.write_report(M, S, summaries, tmp_path / "r.md")
    assert list(verdicts) == ["sim8", "sim7", "sim6", "sim1"]


def test_report_only_sim6_from_the_command_line(fake_runner, tmp_path, capsys):
    out = tmp_path / "partial.md"
    code = cli.main(["report", "--only", "sim6", "--results", str(tmp_path), "--out", str(out)])
    assert code == 0 and fake_runner == ["sim6", "sim1"]
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].split() == ["sim6", "reproduced"] and len(printed) == 2


def test_a_rule_is_checked_before_anything_runs(fake_runner, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('name = "bad"\n[claim]\ntext = "t"\n'
                    'reproduced = ["adaptive.settling_time < sim7:adaptive.setling_time"]\n')
    with pytest.raises(ClaimError, match="bad.toml.*unknown metric 'setling_time'"):
        report.run_all(tmp_path, names=["sim1", str(path)])
    assert fake_runner == []


def test_verdict_line_after_a_run_runs_the_references(fake_runner, tmp_path):
    s = scenarios.load("sim8")
    line = report.verdict_line(s, SYNTHETIC["sim8"], tmp_path)
    assert fake_runner == ["sim7"]
    assert line.startswith("claim: reproduced. adaptive settles in 88.3 s against 56.2 s")
    assert report.verdict_line(user("no rule"), SYNTHETIC["sim8"], tmp_path) is None


def test_generated_text_points_inside_the_repository(fake_runner, tmp_path):
    M, S, summaries = report.run_all(tmp_path, names=["sim1"])
    text = report.write_report(M, S, summaries, tmp_path / "r.md")[0].read_text()
    assert "cosim/report.py" not in text and "design.md section 2" not in text
    assert "docs/design.md section 3" in text
    assert "**Rule.** `cosim/scenarios/sim1.toml` [claim]: reproduced if " \
           "`standard.verdict == 'converged'` (holds)." in text


def test_a_note_is_shown_whatever_the_verdict():
    """[claim] note: rendered for a reproduced claim (where why is not) and for a failed one,
    with its references filled in."""
    claim = {"text": "t", "reproduced": ["adaptive.verdict == 'converged'"],
             "why": "because", "note": "settled in {adaptive.settling_time:.2f} s"}
    metrics = {"standard": run(), "adaptive": run(verdict="converged", settling_time=1.5)}
    j = report.judge_scenario(user(claim), metrics)
    assert (j.verdict, j.why, j.note) == (REPRODUCED, "", "settled in 1.50 s")
    metrics["adaptive"] = run(verdict="bounded", settling_time=2.25)
    j = report.judge_scenario(user(claim), metrics)
    assert (j.verdict, j.why, j.note) == (NOT, "because", "settled in 2.25 s")


LAW_SCENARIOS = ("sim7", "sim8", "sim9", "sim10", "sim11", "reaction_wheel_inertia",
                 "flexible_joint_inertia")


@pytest.mark.parametrize("name", LAW_SCENARIOS)
def test_the_law_claims_judge_the_whole_state_against_both_baselines(fake_analysis, name):
    """The estimating runs' claims on synthetic metrics: the whole state settling no later
    than under both the standard law and the rates run holds, than under rates alone is
    partly, later than both fails; a q1 overshoot twice the baselines' changes nothing, and
    the finding reports it beside the whole-state times."""
    s = scenarios.load(name)
    box = [float(c.split()[-1]) for c in s.law_claim["reproduced"] if "theta_hat_m" in c]
    theta = 0.5 * (box[0] + box[1]) if len(box) == 2 else 0.0
    est = {"final_abs_dq1": 0.0, "final_abs_dq2": 0.0, "theta_hat_min": theta,
           "theta_hat_max": theta, "final_theta_hat": theta}
    others = {"sim7": {r: run() for r in ("standard", "adaptive", "estimating", "rates")}}

    def law(estimating, standard, rates):
        M = {"standard": run(state_settling_time=standard), "adaptive": run(),
             "estimating": run(state_settling_time=estimating, overshoot=80.0, **est),
             "rates": run(state_settling_time=rates)}
        return report.judge_law(s, M, {**others, name: M})

    assert law(2.0, 3.0, 4.0).verdict == REPRODUCED
    assert law(2.0, 1.0, 4.0).verdict == PARTLY
    assert law(5.0, 3.0, 4.0).verdict == NOT
    assert law(2.0, None, 4.0).verdict == REPRODUCED          # never settled: +infinity
    j = law(2.0, 3.0, 4.0)
    assert "80.0 %" in j.finding and "2 s" in j.finding and "4 s" in j.finding
