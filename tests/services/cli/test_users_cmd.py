"""`markerflow users create` / `tokens create` on a scratch SQLite data dir."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from typer.testing import CliRunner

from services.cli.users_cmd import tokens_app, users_app
from services.db import accounts
from services.db.engine import dispose_engines, session_scope
from services.settings import get_settings


@pytest.fixture
def data_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    monkeypatch.setenv("MARKERFLOW_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("MARKERFLOW_ENVIRONMENT", "test")
    monkeypatch.setenv("MARKERFLOW_SECRET_KEY", "users-cmd-tests-secret")
    for var in ("MARKERFLOW_DATABASE_URL", "MARKERFLOW_ARTIFACTS_DIR"):
        monkeypatch.delenv(var, raising=False)
    get_settings.cache_clear()
    yield tmp_path / "data"
    dispose_engines(get_settings().database_url)
    get_settings.cache_clear()


def test_users_create_then_tokens_create(data_dir: Path) -> None:
    runner = CliRunner()
    made = runner.invoke(users_app, ["create", "Ada@Example.org", "--admin"])
    assert made.exit_code == 0, made.output
    token = made.stdout.strip().splitlines()[-1]
    assert token.startswith("mf_")

    again = runner.invoke(tokens_app, ["create", "ada@example.org", "--name", "laptop"])
    assert again.exit_code == 0, again.output
    second = again.stdout.strip().splitlines()[-1]
    assert second.startswith("mf_") and second != token

    with session_scope(get_settings().database_url) as db:
        for plaintext in (token, second):
            user = accounts.authenticate_token(db, plaintext)
            assert user is not None and user.email == "ada@example.org" and user.is_admin
        names = [t.name for t in accounts.list_tokens(db, user_id=user.id)]
    assert names == ["default", "laptop"]


def test_errors_are_one_line_and_exit_1(data_dir: Path) -> None:
    runner = CliRunner()
    assert runner.invoke(users_app, ["create", "bob@example.org"]).exit_code == 0
    dup = runner.invoke(users_app, ["create", "BOB@example.org"])
    assert dup.exit_code == 1 and "already registered" in dup.output
    bad = runner.invoke(users_app, ["create", "not-an-email"])
    assert bad.exit_code == 1 and "not an email address" in bad.output
    missing = runner.invoke(tokens_app, ["create", "nobody@example.org"])
    assert missing.exit_code == 1 and "not found" in missing.output
    assert "Traceback" not in dup.output + bad.output + missing.output
