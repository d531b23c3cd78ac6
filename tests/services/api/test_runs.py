from __future__ import annotations

from fastapi.testclient import TestClient

from models.registry import load_registry
from pipeline.camera import cameras_from_dict
from pipeline.config import CameraSelection, RunConfig
from pipeline.enhancement.choice import default_enhancer
from pipeline.pose.keypoint_files import inspect_keypoints_npz
from pipeline.stage_configs import FilterConfig
from pipeline.synthetic.trials import synthesize_trial
from pipeline.synthetic.views import write_keypoint_upload
from services.api.app import create_app
from services.db import capture, runs
from services.db.engine import session_scope
from services.db.enums import StepName, StepStatus, TrialStatus
from services.db.runs import settings_hash
from services.db.tables import Run, Trial
from services.queue_contract import RecordingDispatcher
from services.settings import Settings
from services.storage import LocalArtifactStore
from tests.services.api.factory import API, Account, Api, calibration_doc


def _process(api: Api, who: Account, trial_id: int, body: dict | None = None):
    return api.client.post(f"{API}/trials/{trial_id}/process", json=body, headers=who.headers)


ENHANCER = {"enhancer": {"model": "opencap-v0.3"}}


def test_process_creates_a_run_and_enqueues_it(
    api: Api, alice: Account, dispatcher: RecordingDispatcher
) -> None:
    session = api.session(alice)
    trial_id = api.uploaded_trial(alice, session["id"])
    run = api.ok(_process(api, alice, trial_id, {"filter": {"cutoff_hz": 8}}), 202)
    assert dispatcher.run_ids == [run["id"]] and run["task_id"].startswith("recorded-")
    assert run["status"] == "queued" and run["trial_id"] == trial_id
    # The whole resolved config is stored: the defaults with the overrides and the cameras.
    expected = RunConfig(
        filter=FilterConfig(cutoff_hz=8.0), selection=CameraSelection(("cam0", "cam1"))
    )
    assert run["settings"] == expected.to_dict()
    # 'auto' stays in the settings; these upload rows have no files to read a layout from,
    # so the run names no enhancer until the worker resolves it
    assert run["settings"]["enhancer"]["model"] == "auto"
    assert run["settings"]["pose"] == {"model": "auto"}
    assert run["settings_hash"] == settings_hash(expected.to_dict())
    assert run["model_versions"]["enhancer"] == {"name": "auto", "version": None}

    # Every step but those its config turns off (dynamics, off by default).
    assert [s["name"] for s in run["steps"]] == [s.value for s in StepName if s != "dynamics"]
    assert all(s["status"] == "pending" for s in run["steps"])
    trial = api.ok(api.client.get(f"{API}/trials/{trial_id}", headers=alice.headers))
    assert (trial["status"], trial["current_run_id"]) == ("queued", run["id"])

    again = _process(api, alice, trial_id)
    assert again.status_code == 409 and again.json()["detail"]["field"] == "status"
    assert dispatcher.run_ids == [run["id"]]
    named = api.ok(_process(api, alice, api.uploaded_trial(alice, session["id"]), ENHANCER), 202)
    assert named["model_versions"]["enhancer"] == {"name": "opencap-v0.3", "version": "0.3"}


def test_process_validates_overrides_and_readiness(
    api: Api, alice: Account, dispatcher: RecordingDispatcher
) -> None:
    session = api.session(alice)
    trial_id = api.uploaded_trial(alice, session["id"])
    unknown = _process(api, alice, trial_id, {"enhancer": {"model": "nope-v9"}})
    assert unknown.status_code == 422
    assert unknown.json()["detail"]["field"] == "enhancer.model"
    assert "opencap-v0.3" in unknown.json()["detail"]["message"]
    pose = _process(api, alice, trial_id, {"pose": {"model": "nope"}})
    assert pose.status_code == 422 and pose.json()["detail"]["field"] == "pose.model"
    assert "'stub'" in pose.json()["detail"]["message"]
    cams = _process(api, alice, trial_id, {"selection": {"cameras": ["cam0", "cam7"]}})
    assert cams.status_code == 422 and "cam7" in cams.json()["detail"]["message"]
    one = _process(api, alice, trial_id, {"selection": {"cameras": ["cam0"]}})
    assert one.status_code == 422 and one.json()["detail"]["field"] == "selection.cameras"
    extra = _process(api, alice, trial_id, {"cutoff": 3})
    assert extra.status_code == 422
    nested_extra = _process(api, alice, trial_id, {"filter": {"cutoff": 3}})
    assert nested_extra.status_code == 422
    assert nested_extra.json()["detail"][0]["loc"] == ["body", "filter", "cutoff"]
    negative = _process(api, alice, trial_id, {"filter": {"cutoff_hz": -1}})
    assert negative.status_code == 422
    assert negative.json()["detail"][0]["loc"] == ["body", "filter", "cutoff_hz"]
    odd = _process(api, alice, trial_id, {"filter": {"order": 3}})
    assert odd.status_code == 422 and odd.json()["detail"]["field"] == "filter"
    flat = _process(api, alice, trial_id, {"filter_cutoff_hz": 8})
    assert flat.status_code == 422 and "filter.cutoff_hz" in flat.json()["detail"][0]["msg"]

    bare = api.trial(alice, session["id"], name="no uploads")
    missing = _process(api, alice, bare["id"])
    assert missing.status_code == 409 and "cam0" in missing.json()["detail"]["message"]
    assert dispatcher.run_ids == []


def test_run_status_steps_and_retry(
    api: Api, alice: Account, dispatcher: RecordingDispatcher, database_url: str
) -> None:
    session = api.session(alice)
    trial_id = api.uploaded_trial(alice, session["id"])
    run_id = api.ok(_process(api, alice, trial_id), 202)["id"]
    early = api.client.post(f"{API}/runs/{run_id}/retry", headers=alice.headers)
    assert early.status_code == 409

    # What a worker would do: pose done, sync fails.
    with session_scope(database_url) as db:
        run = db.get_one(Run, run_id)
        trial = db.get_one(Trial, trial_id)
        capture.set_trial_status(db, trial, TrialStatus.PROCESSING)
        runs.start_run(db, run, worker="gpu-1/7")
        runs.update_step(db, run_id=run_id, name=StepName.POSE, status=StepStatus.RUNNING)
        runs.update_step(db, run_id=run_id, name=StepName.POSE, status=StepStatus.DONE, seconds=4.0)
        runs.update_step(
            db, run_id=run_id, name=StepName.SYNC, status=StepStatus.RUNNING, progress_pct=30
        )
        runs.update_step(
            db,
            run_id=run_id,
            name=StepName.SYNC,
            status=StepStatus.FAILED,
            seconds=1.5,
            error_type="SyncError",
            error_message="cam1: no overlap",
        )
        runs.finish_run(db, run, error_type="SyncError", error_message="cam1: no overlap")
        capture.set_trial_status(db, trial, TrialStatus.FAILED)

    status = api.ok(api.client.get(f"{API}/runs/{run_id}", headers=alice.headers))
    assert (status["status"], status["error_type"], status["worker"]) == (
        "failed",
        "SyncError",
        "gpu-1/7",
    )
    steps = {s["name"]: s for s in status["steps"]}
    assert (steps["pose"]["status"], steps["pose"]["progress_pct"], steps["pose"]["seconds"]) == (
        "done",
        100.0,
        4.0,
    )
    assert (
        steps["sync"]["status"] == "failed" and steps["sync"]["error_message"] == "cam1: no overlap"
    )

    retried = api.ok(api.client.post(f"{API}/runs/{run_id}/retry", headers=alice.headers), 202)
    assert retried["id"] == run_id and retried["status"] == "queued"
    assert retried["error_type"] is None and retried["started_at"] is None
    steps = {s["name"]: s for s in retried["steps"]}
    assert steps["pose"]["status"] == "done"
    assert steps["sync"]["status"] == "pending" and steps["sync"]["attempts"] == 1
    assert dispatcher.run_ids == [run_id, run_id]
    trial = api.ok(api.client.get(f"{API}/trials/{trial_id}", headers=alice.headers))
    assert trial["status"] == "queued"
    twice = api.client.post(f"{API}/runs/{run_id}/retry", headers=alice.headers)
    assert twice.status_code == 409

    listed = api.ok(api.client.get(f"{API}/trials/{trial_id}/runs", headers=alice.headers))
    assert listed["count"] == 1 and listed["data"][0]["steps"][0]["name"] == "pose"
    assert api.ok(
        api.client.get(f"{API}/trials/{trial_id}/runs?status=done", headers=alice.headers)
    ) == {"data": [], "count": 0}


def test_process_session_queues_every_trial(
    api: Api, alice: Account, dispatcher: RecordingDispatcher
) -> None:
    session = api.session(alice)
    ids = [api.uploaded_trial(alice, session["id"], name=f"t{i}") for i in range(3)]
    page = api.ok(
        api.client.post(f"{API}/sessions/{session['id']}/process", headers=alice.headers), 202
    )
    assert page["count"] == 3 and sorted(r["trial_id"] for r in page["data"]) == ids
    assert sorted(dispatcher.run_ids) == sorted(r["id"] for r in page["data"])
    again = api.client.post(f"{API}/sessions/{session['id']}/process", headers=alice.headers)
    assert again.status_code == 409 and len(dispatcher.run_ids) == 3


def test_a_refused_enqueue_fails_the_run_and_answers_503(
    settings: Settings, store: LocalArtifactStore, database_url: str
) -> None:
    refusing = RecordingDispatcher(fail=True)
    with TestClient(create_app(settings, store=store, dispatcher=refusing)) as client:
        api = Api(client, database_url)
        alice = api.account()
        session = api.session(alice)
        trial_id = api.uploaded_trial(alice, session["id"])
        response = _process(api, alice, trial_id)
        assert response.status_code == 503
        trial = api.ok(client.get(f"{API}/trials/{trial_id}", headers=alice.headers))
        assert trial["status"] == "failed"
        run = api.ok(client.get(f"{API}/runs/{trial['current_run_id']}", headers=alice.headers))
        assert (run["status"], run["error_type"]) == ("failed", "DispatchError")
        refusing.fail = False
        retried = api.ok(client.post(f"{API}/runs/{run['id']}/retry", headers=alice.headers), 202)
        assert retried["status"] == "queued" and refusing.run_ids == [run["id"]]


def test_pose_override_is_checked(api: Api, alice: Account) -> None:
    session = api.session(alice)
    trial_id = api.uploaded_trial(alice, session["id"])
    bad = _process(api, alice, trial_id, {"pose": {"model": "hrnet-nope"}})
    assert bad.status_code == 422 and bad.json()["detail"]["field"] == "pose.model"
    assert "add-pose" in bad.json()["detail"]["message"]
    run = api.ok(_process(api, alice, trial_id, {"pose": {"model": "stub"}}), 202)
    assert run["settings"]["pose"] == {"model": "stub"}


def _schema(spec: dict, ref: dict) -> dict:
    """Follow a `$ref` (or the first `anyOf` branch that has one) in the OpenAPI components."""
    for option in [ref, *ref.get("anyOf", [])]:
        if "$ref" in option:
            return spec["components"]["schemas"][option["$ref"].rsplit("/", 1)[1]]
    return ref


def test_settings_out_of_bounds_or_contradicting_are_refused_at_submission(
    api: Api, alice: Account, dispatcher: RecordingDispatcher
) -> None:
    """Issue 27: min_factor 5 > max_factor 0.1 failed in scaling, not at submission, and these
    fields took -1e308 (or 1e10)."""
    session = api.session(alice)
    trial_id = api.uploaded_trial(alice, session["id"])
    crossed = _process(api, alice, trial_id, {"scaling": {"min_factor": 5, "max_factor": 0.1}})
    assert crossed.status_code == 422, crossed.text
    detail = crossed.json()["detail"]
    assert detail["field"] == "scaling" and "below max_factor 0.1" in detail["message"]
    window = {"scaling": {"static_window": {"min_window_s": 3.0}}}
    longer = _process(api, alice, trial_id, window)
    assert longer.status_code == 422 and "at most window_s 1" in longer.json()["detail"]["message"]
    paths = {
        ("scaling", "static_window", "window_step_s"): -1e308,
        ("scaling", "static_window", "start_threshold_mm"): -1e308,
        ("scaling", "static_window", "threshold_step_mm"): -1e308,
        ("scaling", "static_window", "max_threshold_mm"): -1e308,
        ("triangulation", "views", "left_right", "min_gain"): -1e308,
        ("triangulation", "views", "left_right", "min_gain_px"): -1e308,
        ("sync", "min_motion"): 1e10,
    }
    for path, value in paths.items():
        body: dict = {path[-1]: value}
        for key in reversed(path[:-1]):
            body = {key: body}
        refused = _process(api, alice, trial_id, body)
        assert refused.status_code == 422, (path, refused.text)
        assert refused.json()["detail"][0]["loc"] == ["body", *path]
    assert dispatcher.run_ids == []
    accepted = _process(api, alice, trial_id, {"scaling": {"min_factor": 0.8, "max_factor": 1.2}})
    assert accepted.status_code == 202, accepted.text

    spec = api.ok(api.client.get(f"{API}/openapi.json"))
    window = _schema(
        spec,
        _schema(spec, spec["components"]["schemas"]["RunOverrides"]["properties"]["scaling"])[
            "properties"
        ]["static_window"],
    )
    step = window["properties"]["window_step_s"]
    bounds = next((o for o in step.get("anyOf", [step]) if "exclusiveMinimum" in o), step)
    assert (bounds["exclusiveMinimum"], bounds["maximum"]) == (0, 60)
    minimum = _schema(spec, spec["components"]["schemas"]["RunOverrides"]["properties"]["scaling"])
    assert "below max_factor" in minimum["properties"]["min_factor"]["description"]


def test_dynamics_settings_are_checked_at_submission_and_stored_whole(
    api: Api, alice: Account, dispatcher: RecordingDispatcher
) -> None:
    """The dynamics section: off by default, a number or 'auto' for a window bound, and the
    muscle mode (not built) refused with what to use instead, before any run is queued."""
    session = api.session(alice)
    trial_id = api.uploaded_trial(alice, session["id"])
    muscle = _process(api, alice, trial_id, {"dynamics": {"mode": "muscle"}})
    assert muscle.status_code == 422, muscle.text
    assert "'muscle' is not built yet; use 'torque'" in muscle.json()["detail"]["message"]
    for bad in ({"window_start_s": "soon"}, {"window_end_s": -1}, {"mesh_intervals": 1}):
        refused = _process(api, alice, trial_id, {"dynamics": bad})
        assert refused.status_code == 422, (bad, refused.text)
    reversed_window = {"mode": "torque", "window_start_s": 2.0, "window_end_s": 1.0}
    refused = _process(api, alice, trial_id, {"dynamics": reversed_window})
    assert refused.status_code == 422 and "swap them" in refused.json()["detail"]["message"]
    assert dispatcher.run_ids == []
    window = {"mode": "torque", "window_start_s": 0.5, "window_end_s": "auto"}
    accepted = _process(api, alice, trial_id, {"dynamics": window})
    assert accepted.status_code == 202, accepted.text
    run = api.ok(api.client.get(f"{API}/runs/{dispatcher.run_ids[0]}", headers=alice.headers))
    stored = run["settings"]["dynamics"]
    assert stored["mode"] == "torque" and stored["window_start_s"] == 0.5
    assert stored["window_end_s"] == "auto" and stored["mesh_intervals"] == 50


def test_auto_names_the_layouts_enhancer_when_the_run_is_queued(
    api: Api, alice: Account, dispatcher: RecordingDispatcher, tmp_path
) -> None:
    """Real keypoint files: 'auto' is resolved at submission by their layout, with the rule
    the enhancement step applies (pipeline.enhancement.choice)."""
    session = api.session(alice)
    trial_id = api.trial(alice, session["id"], name="walk")["id"]
    truth = synthesize_trial("walk", 1, duration_s=1.0)
    for cam in cameras_from_dict(calibration_doc(), "test"):
        path = write_keypoint_upload(truth.keypoints, cam, tmp_path / f"{cam.name}.npz", "test")
        api.ok(api.upload(alice, trial_id, cam.name, path.read_bytes(), filename=path.name), 201)
    layout = inspect_keypoints_npz(path).layout.name
    run = api.ok(_process(api, alice, trial_id), 202)
    name = default_enhancer(layout)
    version = load_registry().get(name, "enhancer").version
    assert run["settings"]["enhancer"]["model"] == "auto"
    assert run["model_versions"]["enhancer"] == {"name": name, "version": version}


def test_a_run_without_a_report_yet_answers_404(
    api: Api, alice: Account, bob: Account, dispatcher: RecordingDispatcher
) -> None:
    session = api.session(alice)
    run = api.ok(_process(api, alice, api.uploaded_trial(alice, session["id"])), 202)
    got = api.client.get(f"{API}/runs/{run['id']}/report", headers=alice.headers)
    assert got.status_code == 404 and "no report yet" in got.json()["detail"]["message"]
    theirs = api.client.get(f"{API}/runs/{run['id']}/report", headers=bob.headers)
    assert theirs.status_code == 404 and "no report" not in theirs.text
