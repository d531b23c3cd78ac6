"""The uniformly scaled truth model, its static trial and the models scaled on it, shared by
test_scaling.py and test_ik.py (one scaling per test run)."""

from __future__ import annotations

import numpy as np
import opensim as osim
import pytest

from pipeline.opensim.model import add_markers, load_model, scale_uniformly
from pipeline.opensim.scaling import scale_model
from pipeline.opensim.setup import markerset_files
from pipeline.trajectories import Coordinates, MarkerTrajectories
from tests.pipeline.opensim.uniform_subject import HEIGHT_M, SCALE, render


@pytest.fixture(scope="package")
def truth_model() -> osim.Model:
    lstm, body25 = markerset_files("lstm"), markerset_files("body25")
    model = add_markers(load_model(lstm.model), lstm.markers, body25.markers)
    return scale_uniformly(model, SCALE)


@pytest.fixture(scope="package")
def static(truth_model: osim.Model) -> MarkerTrajectories:
    """1.3 s standing still in the default pose, at 30 Hz."""
    still = Coordinates(("pelvis_ty",), np.full((40, 1), 0.94 * SCALE), np.arange(40) / 30.0)
    return render(truth_model, still, 30.0)


@pytest.fixture(scope="package")
def scaled(static: MarkerTrajectories, tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("scaled")
    return {ms: scale_model(static, HEIGHT_M, 70.0, out, markerset=ms) for ms in ("lstm", "body25")}
