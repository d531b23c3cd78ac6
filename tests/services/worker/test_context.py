"""From a run id to the pipeline's inputs (and to the queue), read from a real database and
store."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from pipeline.errors import PipelineError
from pipeline.stage_configs import AUTO_ENHANCER
from services.db import capture
from services.db.engine import session_scope
from services.db.enums import TrialKind
from services.db.migrate import upgrade_head
from services.db.tables import CaptureSession, Upload
from services.queue_contract import DispatchError
from services.settings import Settings
from services.storage import LocalArtifactStore, run_prefix
from services.worker.celery_dispatcher import CeleryDispatcher
from services.worker.context import load_run_context
from tests.scratch_db import scratch_database
from tests.services.worker import scene


@pytest.fixture(scope="module")
def db_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with scratch_database("sqlite", directory=tmp_path_factory.mktemp("db")) as url:
        upgrade_head(url)
        yield url


def _session(db_url: str, tmp_path: Path) -> tuple[LocalArtifactStore, scene.SessionIds]:
    store = LocalArtifactStore(tmp_path / "artifacts")
    trials = {"walk": (TrialKind.DYNAMIC, "drop_jump", None)}
    return store, scene.make_session(db_url, store, tmp_path, trials)


def test_a_run_becomes_the_pipeline_inputs(db_url: str, tmp_path: Path) -> None:
    store, ids = _session(db_url, tmp_path)
    walk = ids.trials["walk"]
    with session_scope(db_url) as db:
        ctx = load_run_context(db, store, walk.run_id)
    assert ctx.cameras == ("cam0", "cam1") and ctx.camera_index == {"cam0": 0, "cam1": 1}
    assert ctx.kind == TrialKind.DYNAMIC and ctx.trial_name == "walk"
    assert ctx.trial.name == f"trial-{walk.trial_id}"  # a folder name never from the user
    assert ctx.trial.source_kind == "keypoints"
    assert all(p.is_file() and p.is_relative_to(store.root) for p in ctx.trial.sources.values())
    assert ctx.out == store.path_for(run_prefix(ids.session_id, walk.trial_id, walk.run_id))
    assert ctx.config.to_dict() == scene.SETTINGS  # the stored config, read back whole
    assert ctx.config.enhancer.model == AUTO_ENHANCER
    assert ctx.config.selection.cameras == ("cam0", "cam1")
    assert ctx.session.subject.height_m == pytest.approx(scene.trial("static").subject.height_m)


def _calibration(db_url: str, session_id: int, rename: dict[str, str] | None) -> None:
    with session_scope(db_url) as db:
        sess = db.get_one(CaptureSession, session_id)
        doc = dict(sess.calibration)
        if rename is None:
            sess.calibration = None
            return
        doc["cameras"] = [{**c, "name": rename.get(c["name"], c["name"])} for c in doc["cameras"]]
        capture.set_calibration(db, sess, doc)


@pytest.mark.parametrize(
    ("rename", "message"),
    [
        (None, "has no calibration"),
        ({"cam0": "../../etc"}, "cannot contain '/'"),
    ],
)
def test_unusable_inputs_are_refused_with_a_reason(
    db_url: str, tmp_path: Path, rename: dict[str, str] | None, message: str
) -> None:
    store, ids = _session(db_url, tmp_path)
    _calibration(db_url, ids.session_id, rename)
    with session_scope(db_url) as db, pytest.raises(PipelineError, match=message):
        load_run_context(db, store, ids.trials["walk"].run_id)


def test_a_missing_upload_names_its_camera(db_url: str, tmp_path: Path) -> None:
    store, ids = _session(db_url, tmp_path)
    walk = ids.trials["walk"]
    with session_scope(db_url) as db:
        db.query(Upload).filter(Upload.trial_id == walk.trial_id, Upload.camera == "cam1").delete()
    with session_scope(db_url) as db, pytest.raises(PipelineError, match="camera\\(s\\) cam1"):
        load_run_context(db, store, walk.run_id)


def test_the_dispatcher_says_when_the_queue_is_down(db_url: str, tmp_path: Path) -> None:
    store, ids = _session(db_url, tmp_path)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # nothing listens there
    settings = Settings(
        data_dir=tmp_path,
        database_url=db_url,
        redis_url=f"redis://127.0.0.1:{port}/0",
        environment="test",
        secret_key="test-signing-key-s24-abcdef",
    )
    started = time.monotonic()
    with pytest.raises(DispatchError, match="did not take run"):
        CeleryDispatcher(settings=settings).enqueue_run(ids.trials["walk"].run_id)
    assert time.monotonic() - started < 20
