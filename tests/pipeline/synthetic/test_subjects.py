"""Synthetic subjects (pipeline.synthetic.subjects): seeded anthropometrics, and the generic
model's stature they scale, re-derived from the model itself."""

from __future__ import annotations

import numpy as np
import opensim
import pytest

from models.registry import load_registry
from pipeline.opensim.model import EYE_HEIGHT_FRACTION, GENERIC_HEIGHT_M
from pipeline.synthetic.subjects import BMI_RANGE, SCALE_RANGE, generic_model, make_subject

pytestmark = pytest.mark.integration


def test_subjects_are_plausible_and_seeded():
    subjects = [make_subject(s) for s in range(60)]
    for s in subjects:
        assert SCALE_RANGE[0] <= s.scale <= SCALE_RANGE[1]
        assert s.height_m == pytest.approx(GENERIC_HEIGHT_M * s.scale)
        assert BMI_RANGE[0] <= s.mass_kg / s.height_m**2 <= BMI_RANGE[1]
    assert make_subject(5) == make_subject(5)
    assert len({s.scale for s in subjects}) == len(subjects)
    assert np.ptp([s.scale for s in subjects]) > 0.15  # spans the range


def test_generic_height_is_derived_from_the_model():
    """Eyes (Coco133), knees and shoulders above the lowest sole point in the neutral pose,
    each over its share of stature (Drillis & Contini 1966; Winter 2009): they agree with
    GENERIC_HEIGHT_M, and their mean is nearer it than to the next centimetre."""
    model = generic_model().clone()
    coco = load_registry().get("pose2sim-simple").file("Markers_Coco133.xml")
    eyes = opensim.MarkerSet(str(coco))
    for name in ("REye", "LEye"):
        model.addMarker(eyes.get(name).clone())
    state = model.initSystem()
    for i in range(model.getCoordinateSet().getSize()):
        model.getCoordinateSet().get(i).setValue(state, 0.0, False)
    model.realizePosition(state)
    ms = model.getMarkerSet()
    y = {ms.get(i).getName(): ms.get(i).getLocationInGround(state)[1] for i in range(ms.getSize())}
    floor = min(v for k, v in y.items() if k.startswith("_sole_"))
    statures = [
        (0.5 * (y["REye"] + y["LEye"]) - floor) / EYE_HEIGHT_FRACTION,
        (y["RKnee"] - floor) / 0.285,
        (0.5 * (y["RShoulder"] + y["LShoulder"]) - floor) / 0.818,
    ]
    assert statures == pytest.approx([GENERIC_HEIGHT_M] * 3, abs=0.01)
    assert float(np.mean(statures)) == pytest.approx(GENERIC_HEIGHT_M, abs=0.005)
