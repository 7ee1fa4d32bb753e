"""``--out``: checked before anything runs; a finished run is never lost."""

from __future__ import annotations

import csv
import errno

import pytest

from fusionlab import runner
from fusionlab.analysis.results import ScenarioResult
from fusionlab.cli.main import main

SCENARIO = """
[scenario]
name = "out test"
repetitions = 1
[[sources]]
name = "synthetic-arm"
params = { duration = 4.0, motion = "elevation" }
[[estimators]]
name = "strapdown"
[body_model]
name = "upper-limb"
"""


@pytest.fixture
def scenario(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SCENARIO)
    return p


@pytest.fixture
def no_runs(monkeypatch):
    """Fail the test if anything starts running."""
    def refuse(*args, **kwargs):
        raise AssertionError("the scenario ran before --out was checked")

    monkeypatch.setattr(runner, "run_scenario", refuse)


@pytest.mark.parametrize("command", ["compare", "simulate"])
def test_out_naming_an_existing_file_fails_before_running(tmp_path, scenario, capsys, no_runs, command):
    existing = tmp_path / "results.csv"
    existing.write_text("keep me")
    assert main([command, str(scenario), "--out", str(existing)]) == 2
    err = capsys.readouterr().err
    assert f"--out {existing}" in err and "existing file" in err
    assert "Traceback" not in err
    assert existing.read_text() == "keep me"


def test_out_under_a_file_fails_before_running(tmp_path, scenario, capsys, no_runs):
    (tmp_path / "plain").write_text("")
    assert main(["compare", str(scenario), "--out", str(tmp_path / "plain" / "sub")]) == 2
    err = capsys.readouterr().err
    assert "cannot write into this directory" in err and "plain" in err


def test_report_out_naming_an_existing_file_fails_before_running(tmp_path, scenario, capsys):
    existing = tmp_path / "report"
    existing.write_text("")
    assert main(["report", str(scenario), "--out", str(existing), "--quiet"]) == 2
    assert "existing file" in capsys.readouterr().err


def test_a_finished_run_that_cannot_be_written_is_saved_elsewhere(tmp_path, scenario, capsys, monkeypatch):
    out = tmp_path / "out"
    write = ScenarioResult.write

    def disk_full(self, out_dir, **kwargs):
        if str(out_dir) == str(out):
            raise OSError(errno.ENOSPC, "No space left on device")
        return write(self, out_dir, **kwargs)

    monkeypatch.setattr(ScenarioResult, "write", disk_full)
    monkeypatch.chdir(tmp_path)
    assert main(["compare", str(scenario), "--out", str(out), "--quiet"]) == 2
    err = " ".join(capsys.readouterr().err.split())
    assert f"could not write the results into {out}: No space left on device" in err
    fallback = [p for p in tmp_path.iterdir() if p.name.startswith("fusionlab-results-out_test-")]
    assert len(fallback) == 1 and str(fallback[0]) in err
    with open(fallback[0] / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["estimator"] for r in rows} == {"strapdown"} and len(rows) > 10
    assert (fallback[0] / "results.json").is_file() and (fallback[0] / "table.md").is_file()


def test_compare_creates_a_missing_out_directory(tmp_path, scenario, capsys):
    out = tmp_path / "a" / "b"
    assert main(["compare", str(scenario), "--out", str(out), "--quiet"]) == 0
    assert (out / "results.csv").is_file()


def test_figures_that_cannot_be_drawn_leave_the_results(tmp_path, scenario, capsys, monkeypatch):
    from fusionlab.figures import scenario as figure_module

    def broken(*args, **kwargs):
        raise ValueError("'yerr' must not contain negative values")

    monkeypatch.setattr(figure_module, "render_scenario_figures", broken)
    out = tmp_path / "out"
    assert main(["compare", str(scenario), "--out", str(out), "--figures", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "could not draw the figures: ValueError" in err and "Traceback" not in err
    assert (out / "results.csv").is_file()
