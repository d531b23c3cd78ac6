import io
import json
from pathlib import Path
from typing import Any

import pytest
from rich.console import Console
from typer.testing import CliRunner

from pipeline.config import RunConfig
from pipeline.enhancement.choice import default_enhancer
from pipeline.report import ReportError, TrialReport, read_report
from pipeline.stage_configs import DEFAULT_ENHANCER
from pipeline.synthetic.sessions import SessionConfig, write_session
from services.cli.main import app
from services.cli.process_cmd import planned_steps, summary_table, sync_cell, trial_reports
from tests.report_docs import make_report, triangulation


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sess") / "s"
    write_session(
        root,
        SessionConfig(
            motions=("static", "squat", "sit_to_stand"),
            seed=21,
            duration_s=2.0,
            resolution=(960, 540),
        ),
    )
    return root


def test_process_from_video_to_kinematics(
    session_dir: Path, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app, ["process", str(session_dir), "-o", str(out), "--pose", "stub", "--ik-workers", "2"]
    )
    assert result.exit_code == 0, result.output
    # OpenSim writes to file descriptor 1, past CliRunner: its log goes to the log files only
    console = capfd.readouterr().out + result.output
    assert "Couldn't find file" not in console and "[info]" not in console, console[:2000]
    assert "Updating Model file" in (out / "model" / "scale_lstm.log").read_text()
    for trial in ("static", "squat", "sit_to_stand"):
        report = read_report(out / trial / "report.json")
        assert report.status == "done"
        # enhancer.model 'auto', resolved from the stub's layout
        assert report.config["enhancer"]["model"] == "auto"
        assert report.steps.enhancement and report.steps.enhancement.layout == "body-25"
        enhancer = report.versions.models["enhancer"].name
        assert enhancer == default_enhancer("body-25") == DEFAULT_ENHANCER
        assert report.config["pose"] == {"model": "stub"}
        assert {c: p.layout for c, p in report.steps.pose.items()} == dict.fromkeys(
            ("cam0", "cam1"), "body-25"
        )
        # the two dynamic trials ran side by side, sharing the two workers
        assert report.resources["ik_workers"] == (2 if trial == "static" else 1)
        assert {"pose:cam0", "pose:cam1", "triangulation", "enhancement"} <= set(report.seconds)
        assert (out / trial / "keypoints.trc").is_file()
        assert (out / trial / "markers.trc").is_file()
        assert (out / trial / "markers.c3d").is_file()
    assert (out / "squat" / "kinematics.mot").is_file()
    ik = read_report(out / "squat" / "report.json").step("ik")
    assert ik["workers"] == 1 and ik["stitch_max_deg"] == 0.0
    bodies = json.loads((out / "squat" / "kinematics_bodies.json").read_text())
    assert len(bodies["times"]) == ik["frames"] and ik["body_transforms_s"] > 0
    assert (out / "model" / "scaled_lstm.osim").is_file()


def test_one_bad_trial_does_not_lose_the_others(session_dir: Path, tmp_path: Path) -> None:
    broken = tmp_path / "broken"
    broken.mkdir()
    for item in session_dir.iterdir():
        if item.name != "output":
            (broken / item.name).symlink_to(item)
    (broken / "videos").unlink()
    (broken / "videos").mkdir()
    for trial in ("static", "squat", "sit_to_stand"):
        (broken / "videos" / trial).symlink_to(session_dir / "videos" / trial)
    (broken / "videos" / "squat").unlink()
    (broken / "videos" / "squat").mkdir()
    (broken / "videos" / "squat" / "cam0.mp4").write_bytes(b"not a video")
    (broken / "videos" / "squat" / "cam1.mp4").symlink_to(
        session_dir / "videos" / "squat" / "cam1.mp4"
    )
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["process", str(broken), "-o", str(out), "--pose", "stub"])
    assert result.exit_code == 1
    assert "squat" in result.output and "cam0" in result.output
    bad = read_report(out / "squat" / "report.json")
    assert bad.status == "failed" and bad.failed_step == "pose:cam0"
    assert "cam0" not in bad.steps.pose and bad.steps.triangulation is None
    assert read_report(out / "sit_to_stand" / "report.json").status == "done"
    assert (out / "sit_to_stand" / "kinematics.mot").is_file()


def test_invalid_session_names_every_problem(tmp_path: Path) -> None:
    (tmp_path / "session.json").write_text(
        json.dumps(
            {
                "format": "markerflow-session",
                "version": 1,
                "subject": {"height_m": 1.7, "mass_kg": 900},
                "calibration": "missing.json",
                "trials": [],
            }
        )
    )
    result = CliRunner().invoke(app, ["process", str(tmp_path)])
    assert result.exit_code == 1
    assert "mass_kg 900" in result.output and "missing.json" in result.output
    assert "trials" in result.output and "Traceback" not in result.output


def _report(kind: str, offsets: dict[str, int], method: str = "auto") -> TrialReport:
    sync = {c: {"offset_frames": o} for c, o in offsets.items()}
    tri = triangulation(frames=1234, sync=sync, sync_method=method, reprojection_px={"mean": 11.95})
    flags = [{"reason": "camera", "message": "cam03 stands out"}]
    unc = {"flags": flags, "dofs": {"a": {"sigma_deg": 4.0}, "b": {"sigma_deg": 12.25}}}
    ik = {"frames": 1234, "marker_rms_mm": {"mean": 21.5, "max": 30.0}}
    results = {
        "triangulation": tri,
        "ik": ik,
        **({"uncertainty": unc} if kind == "dynamic" else {}),
    }
    return make_report(results, kind=kind, seconds={"pose:cam01": 100.25, "ik": 3.0})


def test_summary_fits_80_columns_one_line_per_trial() -> None:
    cams = ("cam01", "cam02", "cam03", "cam04")
    failure = {"failed_step": "pose:cam02", "error_type": "VideoError", "error": "no frames"}
    reports = {
        "static": _report("static", dict.fromkeys(cams, 0)),
        "sit_to_stand": _report("dynamic", {"cam01": 0, "cam02": 0, "cam03": 2, "cam04": 0}),
        "demo": _report("dynamic", dict.fromkeys(cams, 0), method="none"),
        "walk": make_report({}, status="failed", failure=failure, seconds={"pose:cam01": 1.0}),
    }
    console = Console(width=80, record=True, file=io.StringIO())
    # as `process` reads process_session's reports: their JSON, through the schema
    console.print(summary_table(trial_reports({n: _json(r) for n, r in reports.items()})))
    lines = console.export_text().splitlines()
    assert max(len(line) for line in lines) <= 80
    rows = {line.split()[0]: line for line in lines if line.strip()}
    assert len(rows) == 2 + len(reports), "\n".join(lines)  # header, rule, one line a trial
    assert "cam03 +2" in rows["sit_to_stand"] and "cam01" not in rows["sit_to_stand"]
    assert "all 0" in rows["static"] and " off " in rows["demo"]
    assert "failed" in rows["walk"] and "103.2" in rows["demo"]
    # The mean stated 1-sigma, "!" when the run flagged itself; none for a static trial.
    assert " 8.1! " in rows["demo"] and "!" not in rows["static"]


def _json(report: TrialReport) -> dict[str, Any]:
    return json.loads(report.model_dump_json())


@pytest.mark.parametrize(
    ("first_frame", "problem"),
    [(None, "first_frame: Field required"), ({"cam01": "three"}, "first_frame.cam01")],
)
def test_a_report_off_the_schema_fails_naming_trial_and_field(
    first_frame: dict[str, Any] | None, problem: str
) -> None:
    doc = _json(_report("dynamic", {"cam01": 0}))
    tri = doc["steps"]["triangulation"]
    if first_frame is None:
        del tri["first_frame"]
    else:
        tri["first_frame"] = first_frame
    with pytest.raises(ReportError, match=rf"trial squat: .*steps\.triangulation\.{problem}"):
        trial_reports({"static": _json(_report("static", {})), "squat": doc})


def test_the_progress_total_is_the_tables_steps(session_dir: Path) -> None:
    from pipeline.session import load_session

    session = load_session(session_dir)
    # static: 2 poses, triangulation, enhancement, scaling; each dynamic trial: 2 poses,
    # triangulation, enhancement, IK, uncertainty.
    assert planned_steps(session, 2, RunConfig()) == 5 + 2 * 6


@pytest.mark.parametrize(
    ("offsets", "method", "cell"),
    [
        ({}, "auto", ""),
        ({"a": 0, "b": 0}, "auto", "all 0"),
        ({"a": 0, "b": -3, "c": 1}, "reprojection", "b -3, c +1"),
        ({"a": 0, "b": 0}, "none", "off"),
    ],
)
def test_sync_cell(offsets: dict[str, int], method: str, cell: str) -> None:
    assert sync_cell(_report("dynamic", offsets, method).steps.triangulation) == cell
    assert sync_cell(None) == ""


def test_a_config_file_turns_dynamics_on_and_the_options_given_override_it(
    tmp_path: Path,
) -> None:
    """`--config` sets every setting (here dynamics on a standing trial); an option given on
    the command line wins over the file; a file that is not a JSON object is refused."""
    root = tmp_path / "s"
    write_session(
        root, SessionConfig(motions=("static",), seed=21, duration_s=2.0, resolution=(960, 540))
    )
    doc = json.loads((root / "session.json").read_text())
    stand = {**doc["trials"][0], "name": "stand", "kind": "dynamic"}
    doc["trials"].append(stand)  # the same standing videos, as a dynamic trial
    (root / "session.json").write_text(json.dumps(doc))
    config = tmp_path / "run.json"
    dynamics = {"mode": "torque", "window_start_s": 0.5, "window_end_s": 0.8, "mesh_intervals": 10}
    config.write_text(
        json.dumps(
            {"filter": {"cutoff_hz": 6.0}, "uncertainty": {"mode": "off"}, "dynamics": dynamics}
        )
    )
    out = tmp_path / "out"
    args = ["process", str(root), "-o", str(out), "--pose", "stub", "--config", str(config)]
    result = CliRunner().invoke(app, [*args, "--cutoff-hz", "8"])
    assert result.exit_code == 0, result.output
    report = read_report(out / "stand" / "report.json")
    assert report.config["filter"]["cutoff_hz"] == 8.0  # the option given
    assert report.config["pose"] == {"model": "stub"}
    assert report.config["dynamics"]["window_end_s"] == 0.8  # the file's
    assert report.steps.dynamics is not None and report.steps.dynamics.status == "Solve_Succeeded"
    assert "stand dynamics: Solve_Succeeded" in " ".join(result.output.split())
    assert (out / "stand" / "dynamics_grf.mot").is_file()
    assert read_report(out / "static" / "report.json").steps.dynamics is None

    config.write_text("[1, 2]")
    refused = CliRunner().invoke(app, args)
    assert refused.exit_code != 0
    assert "--config" in refused.output and "JSON object" in refused.output
