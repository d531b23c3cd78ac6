from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect, text
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from pipeline.run.steps import recorded_steps
from services.db import tables  # noqa: F401  (registers the tables)
from services.db.accounts import create_user
from services.db.base import Base
from services.db.capture import create_session, create_trial
from services.db.engine import make_engine
from services.db.enums import StepName, TrialKind
from services.db.migrate import ALEMBIC_INI, alembic_config, downgrade, upgrade_head
from services.db.runs import create_run
from services.db.subjects import create_subject
from services.settings import get_settings

MODEL_TABLES = set(Base.metadata.tables)
HEAD = "0005"


def _tables(url: str) -> set[str]:
    engine = make_engine(url)
    try:
        return set(inspect(engine).get_table_names())
    finally:
        engine.dispose()


def _revision(url: str) -> str | None:
    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            return MigrationContext.configure(conn).get_current_revision()
    finally:
        engine.dispose()


def test_upgrade_head_creates_every_table(empty_database_url: str) -> None:
    upgrade_head(empty_database_url)
    assert _tables(empty_database_url) == MODEL_TABLES | {"alembic_version"}
    assert _revision(empty_database_url) == HEAD


def test_migrated_schema_matches_the_models(empty_database_url: str) -> None:
    upgrade_head(empty_database_url)
    engine = make_engine(empty_database_url)
    try:
        with engine.connect() as conn:
            context = MigrationContext.configure(conn, opts={"compare_type": True})
            assert compare_metadata(context, Base.metadata) == []
    finally:
        engine.dispose()


def test_the_step_columns_accept_exactly_the_tables_steps(empty_database_url: str) -> None:
    """StepName is the steps' table's (pipeline.run.steps); the migrated CHECK constraints must say
    the same. A step added to the table fails here until a migration adds it."""
    assert [s.value for s in StepName] == list(recorded_steps())
    upgrade_head(empty_database_url)
    engine = make_engine(empty_database_url)
    try:
        with Session(engine) as db:
            user = create_user(db, email="steps@example.org")
            subject = create_subject(db, owner_id=user.id, name="S", height_m=1.7, mass_kg=70)
            session = create_session(db, owner_id=user.id, subject_id=subject.id)
            trial = create_trial(db, session, name="walk", kind=TrialKind.DYNAMIC)
            run = create_run(db, trial, pipeline_version="0", model_versions={}, settings={})
            db.commit()  # one run_steps row per StepName: each passes the CHECK
            assert [s.name for s in run.steps] == list(StepName)
            run_id = run.id
        for column, insert in (
            (
                "run_steps.name",
                "INSERT INTO run_steps (run_id, name, status, progress_pct, "
                "attempts, updated_at) VALUES (:run, :name, 'pending', 0, 0, CURRENT_TIMESTAMP)",
            ),
            (
                "artifacts.step",
                "INSERT INTO artifacts (run_id, step, kind, storage_key, "
                "size_bytes, sha256, created_at) VALUES (:run, :name, 'report_json', 'k', 1, "
                "'0', CURRENT_TIMESTAMP)",
            ),
        ):
            with engine.connect() as conn, pytest.raises(IntegrityError, match="(?i)check"):
                conn.execute(text(insert), {"run": run_id, "name": "not_a_step"})
                pytest.fail(f"{column} took a step the table does not have")
    finally:
        engine.dispose()


def test_downgrade_and_upgrade_again_with_data(empty_database_url: str) -> None:
    upgrade_head(empty_database_url)
    engine = make_engine(empty_database_url)
    try:
        with Session(engine) as db:
            user = create_user(db, email="cycle@example.org")
            subject = create_subject(db, owner_id=user.id, name="S", height_m=1.7, mass_kg=70)
            session = create_session(db, owner_id=user.id, subject_id=subject.id)
            trial = create_trial(db, session, name="walk", kind=TrialKind.DYNAMIC)
            create_run(db, trial, pipeline_version="0.1.0", model_versions={}, settings={})
            db.commit()  # leaves the trials <-> runs cycle populated
    finally:
        engine.dispose()

    downgrade(empty_database_url, "base")
    assert _tables(empty_database_url) == {"alembic_version"}
    assert _revision(empty_database_url) is None

    upgrade_head(empty_database_url)
    assert _tables(empty_database_url) == MODEL_TABLES | {"alembic_version"}


def test_upgrade_head_is_idempotent_and_ignores_cwd(
    empty_database_url: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    upgrade_head(empty_database_url)
    upgrade_head(empty_database_url)
    assert _revision(empty_database_url) == HEAD


def test_url_defaults_to_settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    url = f"sqlite:///{tmp_path / 'from-settings.db'}"
    monkeypatch.setenv("MARKERFLOW_ENVIRONMENT", "test")
    monkeypatch.setenv("MARKERFLOW_DATABASE_URL", url)
    get_settings.cache_clear()
    try:
        upgrade_head()
    finally:
        get_settings.cache_clear()
    assert _revision(url) == HEAD


def test_alembic_cli_takes_x_url(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "alembic",
            "-c",
            str(ALEMBIC_INI),
            "-x",
            f"url={url}",
            "upgrade",
            "head",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert _revision(url) == HEAD


def test_offline_sql_for_postgresql() -> None:
    config = alembic_config("postgresql+psycopg://nobody@localhost/none")
    buffer = io.StringIO()
    config.output_buffer = buffer
    with contextlib.redirect_stdout(buffer):
        command.upgrade(config, "head", sql=True)
    sql = buffer.getvalue()
    assert "CREATE TABLE runs" in sql
    assert "ALTER TABLE trials ADD CONSTRAINT fk_trials_current_run_id_runs" in sql


def test_check_constraints_guard_enum_columns(empty_database_url: str) -> None:
    upgrade_head(empty_database_url)
    engine = make_engine(empty_database_url)
    try:
        with engine.connect() as conn, pytest.raises(IntegrityError, match="(?i)check"):
            conn.execute(
                text(
                    "INSERT INTO users (email, is_admin, created_at) "
                    "VALUES ('c@example.org', false, CURRENT_TIMESTAMP)"
                )
            )
            conn.execute(
                text(
                    "INSERT INTO subjects (owner_id, name, height_m, mass_kg, sex, notes,"
                    " created_at) SELECT id, 'S', 1.7, 70, 'unknown', '', CURRENT_TIMESTAMP"
                    " FROM users"
                )
            )
    finally:
        engine.dispose()


def test_a_subject_without_a_height_survives_0002_and_blocks_its_downgrade(
    empty_database_url: str,
) -> None:
    """0002 makes the height optional and keeps the rows of 0001; going back below it is
    refused while a subject has no height, rather than inventing one."""
    from services.db.migrate import upgrade

    upgrade(empty_database_url, "0001")
    engine = make_engine(empty_database_url)
    try:
        with engine.begin() as conn:
            conn.execute(
                text(
                    "INSERT INTO users (email, is_admin, created_at) "
                    "VALUES ('h@example.org', false, CURRENT_TIMESTAMP)"
                )
            )
            conn.execute(
                text(
                    "INSERT INTO subjects (owner_id, name, height_m, mass_kg, notes, created_at)"
                    " SELECT id, 'known', 1.7, 70, '', CURRENT_TIMESTAMP FROM users"
                )
            )
        upgrade_head(empty_database_url)
        with Session(engine) as db:
            owner = db.scalar(text("SELECT id FROM users"))
            create_subject(db, owner_id=owner, name="auto", height_m=None, mass_kg=70)
            db.commit()
        with engine.connect() as conn:
            rows = dict(conn.execute(text("SELECT name, height_m FROM subjects")).all())
        assert rows == {"known": 1.7, "auto": None}
        with pytest.raises(RuntimeError, match="1 subject.*no height"):
            downgrade(empty_database_url, "0001")
        # 0002's downgrade refused; 0003's (data only) may have run before it, on SQLite.
        assert _revision(empty_database_url) in ("0002", HEAD)
        with engine.begin() as conn:
            conn.execute(text("UPDATE subjects SET height_m = 1.8 WHERE name = 'auto'"))
        downgrade(empty_database_url, "0001")
        assert _revision(empty_database_url) == "0001"
        with engine.connect() as conn:
            rows = dict(conn.execute(text("SELECT name, height_m FROM subjects")).all())
        assert rows == {"known": 1.7, "auto": 1.8}
    finally:
        engine.dispose()


def _as_json(value: object) -> object:
    """A JSON column's value as a plain row gives it: text on SQLite, decoded on PostgreSQL."""
    return json.loads(value) if isinstance(value, str) else value


def test_flat_run_settings_become_the_whole_nested_config(empty_database_url: str) -> None:
    from dataclasses import replace

    from pipeline.config import CameraSelection, RunConfig
    from pipeline.stage_configs import EnhancerConfig, FilterConfig, IKConfig, UncertaintyConfig
    from services.db.batches import create_batch
    from services.db.runs import settings_hash
    from services.db.tables import Batch, Run

    flat = {"enhancer": "opencap-v0.3", "filter_cutoff_hz": 8.0, "cameras": ["cam0", "cam1"]}
    flat["pose"] = "stub"
    upgrade_head(empty_database_url)
    engine = make_engine(empty_database_url)
    try:
        with Session(engine) as db:
            user = create_user(db, email="flat@example.org")
            subject = create_subject(db, owner_id=user.id, name="S", height_m=1.7, mass_kg=70)
            session = create_session(db, owner_id=user.id, subject_id=subject.id)
            trial = create_trial(db, session, name="walk", kind=TrialKind.DYNAMIC)
            batch = create_batch(db, owner_id=user.id, filter={}, settings={"filter_cutoff_hz": 6})
            run = create_run(db, trial, pipeline_version="0", model_versions={}, settings=flat)
            db.commit()
            run_id, batch_id = run.id, batch.id
        downgrade(empty_database_url, "0002")  # the flat rows, as 0002 left them
        upgrade_head(empty_database_url)
        with Session(engine) as db:
            run = db.get_one(Run, run_id)
            config = RunConfig.from_dict(run.settings)
            # Filled in with the defaults those runs ran with (IK at 1e-7, the enhancer
            # named, not 'auto', and no uncertainty step then), not today's.
            expected = RunConfig(
                selection=CameraSelection(("cam0", "cam1")),
                filter=FilterConfig(cutoff_hz=8.0),
                enhancer=EnhancerConfig(model="opencap-v0.3"),
                ik=IKConfig(accuracy=1e-7),
                uncertainty=UncertaintyConfig(mode="off"),
            )
            assert config.pose.model == "stub" and config.enhancer.model == "opencap-v0.3"
            assert config == replace(expected, pose=config.pose, ik_workers=config.ik_workers)
            assert run.settings == config.to_dict()
            assert run.settings_hash == settings_hash(run.settings)
            assert db.get_one(Batch, batch_id).settings == {"filter": {"cutoff_hz": 6}}
        downgrade(empty_database_url, "0002")
        # Read as rows: the models describe head, with columns 0002 does not have.
        with engine.connect() as conn:
            stored, digest = conn.execute(
                text("SELECT settings, settings_hash FROM runs WHERE id = :i"), {"i": run_id}
            ).one()
            batch = conn.execute(
                text("SELECT settings FROM batches WHERE id = :i"), {"i": batch_id}
            ).scalar_one()
        assert _as_json(stored) == flat and digest == settings_hash(flat)
        assert _as_json(batch) == {"filter_cutoff_hz": 6}
    finally:
        engine.dispose()
