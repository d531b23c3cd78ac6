"""A bounded schemathesis run against the app on SQLite (the embedded configuration), with
every check on: no 5xx, and every answer as the OpenAPI spec says (status, headers, body,
content type), for a fixed seed and case count (well under two minutes).

positive_data_acceptance also accepts 422: some rules a JSON Schema cannot state (R is a
rotation, a camera exists in the session, the trial is ready) refuse schema-valid data.

This is the short run CI affords; the long black-box one (every check, at least 20,000 cases,
against a real `markerflow serve`, with the same config) is
`.venv/bin/python -m benchmarks.schemathesis_run --max-examples 420 --seed 27`.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, given, seed, settings
from hypothesis.errors import Unsatisfiable
from schemathesis.config import SchemathesisConfig
from schemathesis.generation import GenerationMode

from services.api.app import create_app
from services.db import accounts
from services.db.engine import session_scope
from services.db.migrate import upgrade_head
from services.queue_contract import RecordingDispatcher
from services.settings import Settings

SEED = 20261217
EXAMPLES_PER_OPERATION = 3
TOKEN: dict[str, str] = {}


@pytest.fixture(scope="module")
def web_schema(tmp_path_factory: pytest.TempPathFactory) -> Iterator[schemathesis.BaseSchema]:
    tmp: Path = tmp_path_factory.mktemp("schemathesis")
    settings_ = Settings(
        environment="test",
        data_dir=tmp / "data",
        secret_key="schemathesis-secret-not-default",
        max_upload_bytes=64 * 1024,
        # schemathesis sends wrong tokens on purpose (ignored_auth); do not lock it out.
        auth_failures_per_minute=1_000_000,
    )
    settings_.ensure_dirs()
    upgrade_head(settings_.database_url)
    with session_scope(settings_.database_url) as db:
        _, issued = accounts.create_user_with_token(db, email="fuzz@example.org", is_admin=True)
        TOKEN["value"] = issued.plaintext
    app = create_app(settings_, dispatcher=RecordingDispatcher())
    config = SchemathesisConfig.from_dict(
        {
            "checks": {
                "positive_data_acceptance": {
                    "expected-statuses": ["2xx", "3xx", "401", "403", "404", "409", "422", "429"]
                }
            }
        }
    )
    yield schemathesis.openapi.from_asgi("/api/v1/openapi.json", app, config=config)


def _run(operation: schemathesis.APIOperation, mode: GenerationMode) -> str | None:
    """Run one operation's cases in one generation mode; the failure, or None."""

    @seed(SEED)
    @settings(
        max_examples=EXAMPLES_PER_OPERATION,
        derandomize=True,
        deadline=None,
        database=None,
        phases=[Phase.explicit, Phase.generate],
        suppress_health_check=list(HealthCheck),
    )
    @given(case=operation.as_strategy(generation_mode=mode))
    def check(case: schemathesis.Case) -> None:
        case.call_and_validate(headers={"Authorization": f"Bearer {TOKEN['value']}"})

    try:
        check()
    except Unsatisfiable:
        return None  # nothing to generate in this mode (no parameters to break)
    except Exception as exc:  # noqa: BLE001 (every failure is collected, then reported)
        return f"{operation.label} [{mode.value}]: {exc}"[:3000]
    return None


def test_api_matches_its_spec(web_schema: schemathesis.BaseSchema) -> None:
    operations = [result.ok() for result in web_schema.get_all_operations()]
    assert len(operations) > 30
    failures = [
        failure
        for operation in operations
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE)
        if (failure := _run(operation, mode)) is not None
    ]
    assert failures == [], "\n\n".join(failures)
