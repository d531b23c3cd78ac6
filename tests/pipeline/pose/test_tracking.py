import numpy as np
import pytest

from pipeline.errors import InputShapeError
from pipeline.pose.tracking import (
    TrackingConfig,
    TrackState,
    box_area,
    boxes_from_keypoints,
    iou,
    select_subject,
    track_step,
)


def box(cx: float, cy: float, w: float, h: float) -> list[float]:
    return [cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]


def shuffled(frames: list[list[list[float]]], subject: list[int], seed: int = 0):  # noqa: ANN201
    """Shuffle each frame's candidates; return them and where the subject went."""
    rng = np.random.default_rng(seed)
    out, where = [], []
    for cands, s in zip(frames, subject, strict=True):
        order = rng.permutation(len(cands))
        out.append(np.array(cands, float)[order].reshape(-1, 4))
        where.append(int(np.flatnonzero(order == s)[0]) if s >= 0 else -1)
    return out, np.array(where)


def test_largest_person_first() -> None:
    frames = [np.array([box(100, 200, 50, 100), box(300, 200, 100, 200), box(500, 200, 80, 160)])]
    np.testing.assert_array_equal(select_subject(frames), [1])


def test_briefly_larger_bystander_does_not_take_over() -> None:
    frames, subject = [], []
    for t in range(40):
        grow = 2.0 if 15 <= t < 22 else 0.8  # walks up to the camera and away again
        frames.append([box(320 + t, 240, 100, 200), box(120, 240, 100 * grow, 200 * grow)])
        subject.append(0)
    cands, want = shuffled(frames, subject)
    np.testing.assert_array_equal(select_subject(cands), want)


def test_crossing_bystander_does_not_take_over() -> None:
    frames, subject = [], []
    for t in range(50):
        me = box(100 + 8 * t, 240, 100, 200)  # subject walks right
        near = 1.25 - 0.02 * abs(t - 25)  # a bystander walks left, larger as they cross
        other = box(500 - 8 * t, 250, 100 * near, 200 * near)
        frames.append([me, other])
        subject.append(0)
    cands, want = shuffled(frames, subject, seed=3)
    np.testing.assert_array_equal(select_subject(cands), want)


def test_missing_frames_then_reacquire_largest() -> None:
    cfg = TrackingConfig(max_lost_frames=3)
    frames = [
        [box(100, 100, 50, 100)],
        [],
        [],
        [],
        [],
        [box(400, 100, 60, 120), box(100, 100, 10, 20)],
    ]
    cands = [np.array(f, float).reshape(-1, 4) for f in frames]
    np.testing.assert_array_equal(select_subject(cands, cfg), [0, -1, -1, -1, -1, 0])
    # a far-away person is not the subject while the subject is only briefly gone
    short = cands[:2] + [np.array([box(400, 100, 50, 100)])]
    np.testing.assert_array_equal(select_subject(short, cfg), [0, -1, -1])


def test_keypoint_candidates() -> None:
    def person(cx: float, scale: float) -> np.ndarray:
        pts = np.array([[0, -1], [0, 1], [-0.3, 0], [0.3, 0]]) * scale * 100 + [cx, 200]
        return np.concatenate([pts, np.full((4, 1), 0.9)], axis=1)

    frames = [np.stack([person(100, 0.5), person(400, 1.0)]), np.stack([person(405, 1.0)])]
    np.testing.assert_array_equal(select_subject(frames), [1, 0])
    kp = person(0, 1.0)[None]
    kp[0, 0, 2] = 0.0  # unconfident points don't span the box
    np.testing.assert_allclose(boxes_from_keypoints(kp), [[-30, 200, 30, 300]])


def test_iou_and_bad_shapes() -> None:
    np.testing.assert_allclose(iou(np.array([0, 0, 2, 2.0]), np.array([[1, 1, 3, 3.0]])), [1 / 7])
    with pytest.raises(InputShapeError):
        select_subject([np.zeros((2, 5))])


def _reference_step(state: TrackState, boxes: np.ndarray, config: TrackingConfig):
    """track_step as it was written in numpy (before its Python-float rewrite): the
    reference the faster one must match, choice for choice."""
    valid = np.isfinite(boxes).all(axis=1) & (box_area(boxes) > 0)
    if state.box is None or state.lost >= config.max_lost_frames:
        if not np.any(valid):
            return -1, TrackState(None, None, 0)
        best = int(np.argmax(np.where(valid, box_area(boxes), -1.0)))
        return best, TrackState(boxes[best].copy(), np.zeros(4), 0)
    steps = state.lost + 1
    velocity = state.velocity if state.velocity is not None else np.zeros(4)
    predicted = state.box + velocity * steps
    if not np.any(valid):
        return -1, TrackState(state.box, velocity, state.lost + 1)
    overlap = np.where(valid, iou(predicted, np.nan_to_num(boxes)), 0.0)
    ratio = box_area(np.nan_to_num(boxes)) / max(box_area(predicted[None])[0], 1e-12)
    score = overlap - config.size_weight * np.abs(np.log(np.maximum(ratio, 1e-12)))
    score = np.where(overlap >= config.min_iou, score, -np.inf)
    if not np.isfinite(score).any():
        return -1, TrackState(state.box, velocity, state.lost + 1)
    best = int(np.argmax(score))
    new_velocity = 0.5 * velocity + 0.5 * (boxes[best] - state.box) / steps
    return best, TrackState(boxes[best].copy(), new_velocity, 0)


@pytest.mark.parametrize("min_iou", [0.1, 0.0])
def test_track_step_makes_the_numpy_references_choices(min_iou: float) -> None:
    """2000 frames of 0-3 drifting, crossing, vanishing people (NaN and empty boxes among
    them): the same index, box and velocity every frame as the numpy reference."""
    rng = np.random.default_rng(7)
    config = TrackingConfig(min_iou=min_iou)
    centres = rng.uniform(100, 900, (3, 2))
    ours, ref = TrackState(), TrackState()
    for t in range(2000):
        centres += rng.normal(0, 8, centres.shape)
        n = int(rng.integers(0, 4))
        size = rng.uniform(20, 200, (n, 2))
        boxes = np.hstack([centres[:n] - size, centres[:n] + size])
        if n and rng.uniform() < 0.1:
            boxes[rng.integers(n)] = np.nan
        if n and rng.uniform() < 0.05:
            boxes[rng.integers(n), 2:] = boxes[rng.integers(n), :2]  # an empty box
        a, ours = track_step(ours, boxes, config)
        b, ref = _reference_step(ref, boxes, config)
        assert a == b, t
        for x, y in ((ours.box, ref.box), (ours.velocity, ref.velocity)):
            assert (x is None) == (y is None), t
            if x is not None:
                np.testing.assert_array_equal(x, y)
        assert ours.lost == ref.lost
