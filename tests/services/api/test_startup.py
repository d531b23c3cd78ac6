"""What the API does when it starts, and what it does not load."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from fastapi.testclient import TestClient

from services.api.app import create_app
from services.queue_contract import RecordingDispatcher
from services.settings import Settings


class WarmableDispatcher(RecordingDispatcher):
    def __init__(self) -> None:
        super().__init__()
        self.warmed = 0

    def warm(self) -> None:
        self.warmed += 1


def _settings(tmp_path: Path) -> Settings:
    return Settings(
        environment="test", data_dir=tmp_path / "data", secret_key="test-signing-key-s32-abcdef"
    )


def test_a_warm_app_builds_its_routes_and_warms_the_queue_before_serving(tmp_path: Path) -> None:
    dispatcher = WarmableDispatcher()
    app = create_app(_settings(tmp_path), dispatcher=dispatcher, warm=True)
    assert app.openapi_schema is None and dispatcher.warmed == 0  # nothing at creation
    with TestClient(app) as client:
        assert dispatcher.warmed == 1
        assert app.openapi_schema is not None  # every route walked, its handler built
        assert client.get("/api/v1/health").status_code == 200
    cold = WarmableDispatcher()
    with TestClient(create_app(_settings(tmp_path), dispatcher=cold)):
        assert cold.warmed == 0  # the default, for tests that each make an app


def test_the_api_loads_neither_opensim_nor_onnxruntime() -> None:
    # It lists pose models (pipeline.pose.cards) without running any.
    code = (
        "import sys, services.composition, services.api.processing, pipeline.pose.cards; "
        "heavy = ('opensim', 'onnxruntime', 'pipeline.run.process'); "
        "print(sorted(m for m in heavy if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"
