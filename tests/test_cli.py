"""The idapbc command line: run writes CSVs, metrics and figures; bad input exits 2."""
import json

import pytest
from fmpy.util import read_csv

from cosim import cli


@pytest.fixture(scope="module")
def fmu_dir(fmus):
    return str(fmus["IWIPPlant"].parent)


def test_run_writes_results(tmp_path, fmu_dir, capsys):
    code = cli.main(["run", "sim2", "--stop", "2", "--out", str(tmp_path), "--fmu-dir", fmu_dir])
    assert code == 0
    out = tmp_path / "sim2"
    for run in ("standard", "adaptive"):
        data = read_csv(str(out / f"{run}.csv"))
        assert data.dtype.names[:9] == ("time", "q1", "q2", "p1", "p2", "u", "theta_hat",
                                        "Hd", "yd")
        assert len(data) == 2001 and data["time"][-1] == pytest.approx(2.0)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "ok" and set(metrics["runs"]) == {"standard", "adaptive"}
    assert metrics["runs"]["adaptive"]["theta_true"] == 0.8
    assert (out / "sim2.png").stat().st_size > 10000
    assert "sim2 adaptive" in capsys.readouterr().out


def test_list_names_every_shipped_scenario(capsys):
    assert cli.main(["list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("sim1") and any(line.startswith("sim2") for line in lines)


def test_user_toml_path_works(tmp_path, fmu_dir):
    user = tmp_path / "mine.toml"
    user.write_text('name = "mine"\n[experiment]\nstop = 0.5\n[plant]\nq1_0 = 0.1\n')
    assert cli.main(["run", str(user), "--out", str(tmp_path), "--fmu-dir", fmu_dir]) == 0
    assert (tmp_path / "mine" / "metrics.json").exists()


@pytest.mark.parametrize("args, words", [
    (["run", "sim99"], "unknown scenario"),
    (["run", "sim2", "--step", "0"], "must be > 0"),
    (["run", "sim2", "--stop", "0.0001"], "stop time"),
    (["run", "missing.toml"], "not found"),
])
def test_bad_input_is_one_line_and_exit_code_2(tmp_path, fmu_dir, capsys, args, words):
    code = cli.main(args + ["--out", str(tmp_path), "--fmu-dir", fmu_dir])
    err = capsys.readouterr().err.strip()
    assert code == 2 and words in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_malformed_and_unknown_parameter_toml(tmp_path, fmu_dir, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed\n")
    assert cli.main(["run", str(bad), "--fmu-dir", fmu_dir]) == 2
    assert "malformed" in capsys.readouterr().err
    unknown = tmp_path / "unk.toml"
    unknown.write_text("[plant]\nfriction = 0.1\n")
    assert cli.main(["run", str(unknown), "--fmu-dir", fmu_dir]) == 2
    assert "friction" in capsys.readouterr().err


def test_an_fmu_failing_mid_run_keeps_results_and_exits_1(tmp_path, fmu_dir, capsys):
    """The wheel spun up to 5e7 kg.m2/s leaves the plant's sane range in the first step."""
    user = tmp_path / "blowup.toml"
    user.write_text('name = "blowup"\n[experiment]\nstop = 1.0\n[plant]\np2_0 = 5e7\n')
    code = cli.main(["run", str(user), "--out", str(tmp_path), "--fmu-dir", fmu_dir])
    err = capsys.readouterr().err
    assert code == 1 and "sane range" in err
    metrics = json.loads((tmp_path / "blowup" / "metrics.json").read_text())
    assert metrics["status"] == "error"
    assert metrics["runs"]["standard"]["status"] == "error"
    data = read_csv(str(tmp_path / "blowup" / "standard.csv"))
    assert len(data) == 1 and data["p2"][0] == 5e7
