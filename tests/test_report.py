"""``fusionlab report``: one Markdown file with every table and figure; reuse by file content."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

import fusionlab.analysis.report as report_module
from fusionlab import figures
from fusionlab.analysis.report import build_report, file_sha256
from fusionlab.cli.main import main
from fusionlab.errors import ParameterError
from fusionlab.runner import repetition_seed

ARM = """
[scenario]
name = "tiny_arm"
description = "Elevation, KF against strapdown, a few seconds"
repetitions = 2
seed = 31

[[sources]]
label = "elevation"
name = "synthetic-arm"
params = { motion = "elevation", amplitude_deg = 70.0, duration = 4.0 }

[[estimators]]
name = "zhou-hu-kf"

[[estimators]]
name = "strapdown"

[body_model]
name = "upper-limb"
"""

ORIENTATION = """
[scenario]
name = "tiny_orientation"
description = "Sensor orientations only"
repetitions = 2
seed = 32

[[sources]]
label = "flexion"
name = "synthetic-arm"
params = { motion = "flexion_extension", duration = 4.0 }

[[estimators]]
name = "zhou-hu-kf"

[[estimators]]
label = "madgwick"
name = "ahrs-madgwick"
"""

BROKEN = """
[scenario]
name = "broken"

[[sources]]
name = "synthetic-arm"
params = { motoin = "elevation" }

[[estimators]]
name = "zhou-hu-kf"
"""

IMAGE = re.compile(r"!\[[^\]]*\]\(([^)]+)\)")


def _write_scenarios(d: Path) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "a_arm.toml").write_text(ARM)
    (d / "b_orientation.toml").write_text(ORIENTATION)
    (d / "c_broken.toml").write_text(BROKEN)
    return d


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The CLI's report over a directory of three scenario files, one broken."""
    root = tmp_path_factory.mktemp("report")
    scenarios = _write_scenarios(root / "scenarios")
    out = root / "out"
    code = main(["report", str(scenarios), "--out", str(out), "--quiet"])
    return root, scenarios, out, code


def test_report_has_every_table_and_figure(built):
    _, scenarios, out, code = built
    assert code == 1  # the broken scenario
    text = (out / "report.md").read_text(encoding="utf-8")
    for name in ("tiny_arm", "tiny_orientation"):
        d = out / name
        # the tables exactly as table.md has them
        assert (d / "table.md").read_text(encoding="utf-8").strip() in text
        run = json.loads((d / "run.json").read_text())
        assert run["source_sha256"] == file_sha256(scenarios / ("a_arm.toml" if name == "tiny_arm"
                                                                else "b_orientation.toml"))
        listed = {f"{name}/{f['file']}" for f in run["figures"]}
        linked = {link for link in IMAGE.findall(text) if link.startswith(f"{name}/")}
        assert linked == listed and listed
        for f in run["figures"]:
            assert f"*{f['caption']}*" in text
    for link in IMAGE.findall(text):
        data = (out / link).read_bytes()
        assert data[:8] == figures.PNG_SIGNATURE and len(data) > 5_000
    arm_figs = sorted(p.name for p in (out / "tiny_arm" / "figures").iterdir())
    assert arm_figs == ["errors_angle__elevation.png", "errors_position__elevation.png",
                        "orientation__elevation__forearm.png", "orientation__elevation__upper_arm.png",
                        "position_error_histogram__elevation.png", "trajectories__elevation.png"]
    assert sorted(p.name for p in (out / "tiny_orientation" / "figures").iterdir()) == [
        "errors_angle__flexion.png", "orientation__flexion__forearm.png",
        "orientation__flexion__upper_arm.png"]


def test_report_states_seeds_versions_and_how_to_reproduce(built):
    _, scenarios, out, _ = built
    text = (out / "report.md").read_text(encoding="utf-8")
    assert text.startswith("# fusionlab report")
    assert re.search(r"Generated \d{4}-\d\d-\d\d \d\d:\d\d UTC by fusionlab ", text)
    for dist in ("python", "numpy", "scipy", "fusionlab", "machine"):
        assert re.search(rf"^\| {dist} \| .+ \|$", text, flags=re.MULTILINE)
    assert "Elevation, KF against strapdown, a few seconds" in text
    assert f"fusionlab compare {scenarios / 'a_arm.toml'} --out {out / 'tiny_arm'} --figures" in text
    for seed, n in ((31, 2), (32, 2)):
        listed = ", ".join(f"{i}: {repetition_seed(seed, i)}" for i in range(n))
        assert f"root seed {seed}; repetition seeds (`repetition_seed(root, i)`) {listed}" in text
    assert re.search(r"run time: \d+\.\d s for 4 runs", text)
    assert "Quick report" not in text


def test_a_broken_scenario_is_reported_and_the_others_still_run(built):
    _, _, out, _ = built
    text = (out / "report.md").read_text(encoding="utf-8")
    assert "## Failures" in text
    line = next(ln for ln in text.splitlines() if ln.startswith("* **c_broken**"))
    assert "motoin" in line and "did you mean 'motion'" in line and "c_broken.toml" in line
    assert "## tiny_arm" in text and "## tiny_orientation" in text
    assert not (out / "c_broken").exists()


def test_second_report_reuses_and_a_changed_file_is_rerun(built, tmp_path, monkeypatch):
    _root, scenarios, out, _ = built
    work = tmp_path / "scenarios"
    shutil.copytree(scenarios, work)
    (work / "c_broken.toml").unlink()
    shutil.copytree(out, tmp_path / "out")
    out = tmp_path / "out"
    ran = []
    real = report_module.run_scenario

    def counting(scenario, **kwargs):
        ran.append(scenario.name)
        return real(scenario, **kwargs)

    monkeypatch.setattr(report_module, "run_scenario", counting)
    # the scenario files were copied: same content, so both results are reused
    first = build_report([work], out)
    assert ran == [] and [e.status for e in first.entries] == ["reused", "reused"]
    text = (out / "report.md").read_text(encoding="utf-8")
    assert (out / "tiny_arm" / "table.md").read_text(encoding="utf-8").strip() in text
    assert text.count("(reused: the stored result came from this same scenario file)") == 2
    assert first.ok

    (work / "b_orientation.toml").write_text(ORIENTATION.replace("seed = 32", "seed = 33"))
    second = build_report([work], out)
    assert ran == ["tiny_orientation"]
    assert [e.status for e in second.entries] == ["reused", "ran"]
    run = json.loads((out / "tiny_orientation" / "run.json").read_text())
    assert run["seed"] == 33 and run["source_sha256"] == file_sha256(work / "b_orientation.toml")
    assert f"root seed 33; repetition seeds (`repetition_seed(root, i)`) 0: {repetition_seed(33, 0)}" in (
        out / "report.md").read_text(encoding="utf-8")

    # --rerun runs everything; a removed figure also forces a run
    build_report([work], out, rerun=True, only=["tiny_arm"])
    assert ran == ["tiny_orientation", "tiny_arm"]
    (out / "tiny_arm" / "figures" / "trajectories__elevation.png").unlink()
    build_report([work], out, only=["tiny_arm"])
    assert ran[-1] == "tiny_arm" and len(ran) == 3
    assert (out / "tiny_arm" / "figures" / "trajectories__elevation.png").is_file()


def test_repetitions_override_is_a_different_result_and_is_said(built, tmp_path):
    _, scenarios, _, _ = built
    out = tmp_path / "quick"
    rep = build_report([scenarios / "b_orientation.toml"], out, repetitions=1)
    (entry,) = rep.entries
    assert entry.status == "ran" and entry.repetitions == 1 and entry.file_repetitions == 2
    assert entry.runs == 2 and entry.seeds == (repetition_seed(32, 0),)
    text = (out / "report.md").read_text(encoding="utf-8")
    assert "**Quick report:** every scenario ran with 1 repetition(s)" in text
    assert "--repetitions 1 --out" in text and "(the file sets 2; overridden for this report)" in text
    # the full number of repetitions is not the stored one: it runs again
    again = build_report([scenarios / "b_orientation.toml"], out, rerun=False)
    assert again.entries[0].status == "ran" and again.entries[0].repetitions == 2


def test_only_and_skip_select_by_name_or_stem(built, tmp_path, monkeypatch):
    _, scenarios, _, _ = built
    seen = []
    monkeypatch.setattr(report_module, "run_and_store", lambda scenario, directory, **kw: seen.append(
        scenario.name) or report_module.ScenarioEntry(file=Path(), name=scenario.name, status="ran"))
    rep = build_report([scenarios], tmp_path / "o", only=["tiny_arm", "c_broken"])
    assert seen == ["tiny_arm"] and [e.name for e in rep.entries] == ["tiny_arm", "c_broken"]
    rep = build_report([scenarios], tmp_path / "o", skip=["b_orientation", "c_broken"])
    assert seen == ["tiny_arm", "tiny_arm"] and [e.name for e in rep.entries] == ["tiny_arm"]
    with pytest.raises(ParameterError, match="--only 'tiny_arms' matches no scenario") as exc:
        build_report([scenarios], tmp_path / "o", only=["tiny_arms"])
    assert "tiny_arm" in exc.value.hint


def test_a_scenario_that_fails_to_run_is_reported_and_options_reach_the_runner(built, tmp_path, monkeypatch):
    _, scenarios, _, _ = built
    calls = []
    real = report_module.run_scenario

    def picky(scenario, **kwargs):
        calls.append(dict(kwargs))
        if scenario.name == "tiny_arm":
            raise RuntimeError("no executor today")
        kwargs.pop("executor")
        return real(scenario, **kwargs)

    monkeypatch.setattr(report_module, "run_scenario", picky)
    sentinel = object()
    rep = build_report([scenarios / "a_arm.toml", scenarios / "b_orientation.toml"], tmp_path / "o",
                       executor=sentinel)
    assert [c["executor"] for c in calls] == [sentinel, sentinel]
    assert [e.status for e in rep.entries] == ["failed", "ran"] and not rep.ok
    text = rep.path.read_text(encoding="utf-8")
    assert "* **tiny_arm** (`" in text and "could not run: RuntimeError: no executor today" in text
    assert not (tmp_path / "o" / "tiny_arm" / "run.json").exists()  # never reused as if finished


def test_cli_errors_exit_2(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")]) == 2
    assert "no such file or directory" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty"), "--out", str(tmp_path / "o")]) == 2
    assert "no scenario file" in capsys.readouterr().err


def test_compare_writes_figures_with_out(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(ORIENTATION.replace("repetitions = 2", "repetitions = 1"))
    assert main(["compare", str(path), "--figures", "--quiet"]) == 2
    assert "--figures writes into the --out directory" in capsys.readouterr().err
    out = tmp_path / "res"
    assert main(["compare", str(path), "--out", str(out), "--figures", "--quiet"]) == 0
    pngs = sorted(p.name for p in (out / "figures").iterdir())
    assert pngs == ["errors_angle__flexion.png", "orientation__flexion__forearm.png",
                    "orientation__flexion__upper_arm.png"]
    assert all((out / "figures" / p).read_bytes()[:8] == figures.PNG_SIGNATURE for p in pngs)
    assert "wrote 3 figure(s)" in capsys.readouterr().out
