"""Choosing the subject across cameras, on synthetic two- and three-person scenes."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from pipeline.camera import Camera
from pipeline.errors import InputShapeError
from pipeline.pose.tracking import box_area, boxes_from_keypoints, select_subject
from pipeline.triangulation.subject_selection import (
    SelectionConfig,
    SubjectSelection,
    apply_selection,
    select_across_cameras,
)
from tests.pipeline.scenes import H, W, make_camera

T = 150
FRAMES = np.arange(T)
CAMS = [
    make_camera("cam0", (2.2, 1.3, -3.2), (0.0, 0.9, 0.0)),
    make_camera("cam1", (-2.2, 1.3, -3.2), (0.0, 0.9, 0.0)),
    make_camera("cam2", (0.0, 1.5, 3.5), (0.0, 0.9, 0.0)),
]
#: COCO-17 keypoints of a 1.75 m person facing +z, feet at y = 0.
BODY = np.array([
    (0, 1.62, 0.08), (0.03, 1.66, 0.07), (-0.03, 1.66, 0.07), (0.07, 1.64, 0), (-0.07, 1.64, 0),
    (0.2, 1.42, 0), (-0.2, 1.42, 0), (0.25, 1.12, 0), (-0.25, 1.12, 0), (0.27, 0.85, 0),
    (-0.27, 0.85, 0), (0.1, 0.95, 0), (-0.1, 0.95, 0), (0.1, 0.5, 0), (-0.1, 0.5, 0),
    (0.1, 0.08, 0), (-0.1, 0.08, 0),
])  # fmt: skip
SWING = np.zeros((17, 3))
SWING[[8, 9, 13, 15], 2], SWING[[7, 10, 14, 16], 2] = 1.0, -1.0


def person(path: np.ndarray, height: float = 1.75, facing: float | None = None) -> np.ndarray:
    """Floor path ``(T, 3)`` -> keypoints ``(T, 17, 3)``, facing its way (or ``facing`` rad)."""
    vel = np.gradient(path, axis=0)
    moving = np.linalg.norm(vel, axis=1) > 1e-4
    heading = np.arctan2(vel[:, 0], vel[:, 2]) if facing is None else np.full(len(path), facing)
    local = (
        BODY * height / 1.75
        + 0.15 * np.sin(0.3 * FRAMES)[:, None, None] * SWING * moving[:, None, None]
    )
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    x = c * local[..., 0] + s * local[..., 2]
    z = -s * local[..., 0] + c * local[..., 2]
    return np.stack([x, local[..., 1], z], axis=-1) + path[:, None, :]


def detect(
    people: list[np.ndarray], cams: list[Camera], seed: int, slots: int = 3
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Project, add 1 px noise, drop people mostly hidden behind a nearer one, shuffle.

    Returns per camera candidates ``(T, slots, 17, 3)`` and ``(T, n_people)`` rows (-1: unseen).
    """
    rng = np.random.default_rng(seed)
    candidates, rows = [], []
    for cam in cams:
        kp, depth = [], []
        for X in people:
            uv = cam.project(X.reshape(-1, 3)).reshape(T, 17, 2) + rng.normal(0, 1.0, (T, 17, 2))
            inside = (uv >= 0).all(axis=-1) & (uv[..., 0] < W) & (uv[..., 1] < H)
            uv[~inside] = np.nan
            conf = np.where(inside, rng.uniform(0.6, 0.95, (T, 17)), 0.0)
            kp.append(np.concatenate([uv, conf[..., None]], axis=-1))
            depth.append(X.mean(axis=1) @ cam.R[2] + cam.t[2])
        kp, depth = np.stack(kp, axis=1), np.stack(depth, axis=1)  # (T, N, 17, 3), (T, N)
        seen = (kp[..., 2] > 0).sum(axis=-1) >= 5
        for t in range(T):
            boxes = boxes_from_keypoints(kp[t])
            for p, q in np.ndindex(len(people), len(people)):
                if p != q and depth[t, q] < depth[t, p]:
                    lo, hi = (
                        np.maximum(boxes[p, :2], boxes[q, :2]),
                        np.minimum(boxes[p, 2:], boxes[q, 2:]),
                    )
                    if np.prod(np.clip(hi - lo, 0, None)) > 0.6 * box_area(boxes[p : p + 1])[0]:
                        seen[t, p] = False
        out = np.full((T, slots, 17, 3), np.nan)
        row = np.full((T, len(people)), -1)
        for t in range(T):
            order = rng.permutation(slots)[: len(people)]
            out[t, order[seen[t]]] = kp[t, seen[t]]
            row[t, seen[t]] = order[seen[t]]
        candidates.append(out)
        rows.append(row)
    return candidates, rows


def accuracy(selection: SubjectSelection, rows: list[np.ndarray]) -> list[float]:
    """Per camera, the fraction of frames with the subject's row (or -1 where it is unseen)."""
    return [float(np.mean(i == r[:, 0])) for i, r in zip(selection.indices, rows, strict=True)]


SWAY = np.stack([0.15 * np.sin(FRAMES / 25), 0 * FRAMES, 0.1 * np.sin(FRAMES / 17)], axis=1)
SUBJECT = person(SWAY, facing=np.pi)


def standing_bystander(x: float) -> np.ndarray:
    sway = np.stack([0.05 * np.sin(FRAMES / 9), 0 * FRAMES, 0 * FRAMES], 1)
    return person(np.array([x, 0.0, -1.0]) + sway, height=1.7, facing=np.pi)


@pytest.mark.parametrize(
    ("near", "n_cams"), [(1, 2), (0, 2), (1, 3)], ids=["cam1", "cam0", "cam1-of-3"]
)
def test_bystander_larger_in_one_camera_only(near: int, n_cams: int) -> None:
    bystander = standing_bystander(-1.75 if near == 1 else 1.75)  # close to camera `near`
    cams = CAMS[:n_cams]
    candidates, rows = detect([SUBJECT, bystander], cams, seed=near)
    for c, (cand, row) in enumerate(zip(candidates, rows, strict=True)):
        area = [box_area(boxes_from_keypoints(f[r])) for f, r in zip(cand, row, strict=True)]
        larger = np.mean([a[1] > a[0] for a in area])
        assert larger == (1.0 if c == near else 0.0)  # the scene is what it says
    assert np.mean(select_subject(candidates[near]) == rows[near][:, 0]) == 0  # OpenCap's pick

    selection = select_across_cameras(candidates, cams)
    assert min(accuracy(selection, rows)) >= 0.99
    assert selection.reprojection_px.shape == (T,)
    assert np.nanmedian(selection.reprojection_px) < 2.0  # 1 px noise


@pytest.mark.parametrize("stop_at_x", [None, -0.5], ids=["walks-past", "stops-beside"])
def test_bystander_walking_in_front_never_becomes_the_subject(stop_at_x: float | None) -> None:
    x = 4.0 - 0.06 * FRAMES
    if stop_at_x is not None:
        x = np.maximum(x, stop_at_x)
    bystander = person(np.stack([x, 0 * x, np.full(T, -0.9)], 1), height=1.8)
    candidates, rows = detect([SUBJECT, bystander], CAMS[:2], seed=3)
    hidden = [np.sum(r[:, 0] < 0) for r in rows]
    assert min(hidden) >= 5  # the bystander hides the subject in each camera for a while
    tracked = [np.mean(select_subject(c) == r[:, 0]) for c, r in zip(candidates, rows, strict=True)]
    assert min(tracked) < 0.9  # and per-camera tracking follows the bystander afterwards

    selection = select_across_cameras(candidates, CAMS[:2])
    assert min(accuracy(selection, rows)) >= 0.99
    for index, row in zip(selection.indices, rows, strict=True):
        assert not np.any((index >= 0) & (index == row[:, 1]))


def test_three_people_walking() -> None:
    walk = person(np.stack([0.6 * np.sin(FRAMES / 30), 0 * FRAMES, 0.4 * np.cos(FRAMES / 30)], 1))
    passer = person(np.stack([4.0 - 0.05 * FRAMES, 0 * FRAMES, np.full(T, -1.2)], 1), height=1.8)
    behind = person(np.stack([-1.5 + 0.02 * FRAMES, 0 * FRAMES, np.full(T, 1.0)], 1), 1.6)
    candidates, rows = detect([walk, passer, behind], CAMS[:2], seed=4, slots=4)
    selection = select_across_cameras(candidates, CAMS[:2])
    assert min(accuracy(selection, rows)) >= 0.99


def test_per_camera_choice_names_the_subject() -> None:
    candidates, rows = detect([SUBJECT, standing_bystander(-1.75)], CAMS[:2], seed=5)
    for who in (0, 1):
        choice = [r[:, who] for r in rows]
        selection = select_across_cameras(candidates, CAMS[:2], per_camera_choice=choice)
        for index, row in zip(selection.indices, rows, strict=True):
            assert np.mean(index == row[:, who]) >= 0.99


def test_inconsistent_cameras_keep_each_cameras_choice(caplog: pytest.LogCaptureFixture) -> None:
    candidates, rows = detect([SUBJECT, standing_bystander(-1.75)], CAMS[:2], seed=6)
    with caplog.at_level(logging.WARNING, logger="pipeline.triangulation.subject_selection"):
        wrong = make_camera("cam1", (-2.2, 1.3, -3.2), (0.0, 2.5, 0.0))  # tilted up, uncalibrated
        selection = select_across_cameras(candidates, [CAMS[0], wrong])
    assert "check the calibration and the sync" in caplog.text
    for cand, index in zip(candidates, selection.indices, strict=True):
        np.testing.assert_array_equal(index, select_subject(cand))


def test_apply_selection_picks_rows() -> None:
    cand = np.arange(4 * 2 * 3 * 3, dtype=float).reshape(4, 2, 3, 3)
    selection = SubjectSelection((np.array([0, 1, -1, 1]), np.array([1, 0, 0, -1])), np.zeros(4))
    first, second = apply_selection([cand, cand], selection)
    assert first.shape == second.shape == (4, 3, 3)
    np.testing.assert_array_equal(first[[0, 1, 3]], cand[[0, 1, 3], [0, 1, 1]])
    assert np.isnan(first[2, :, :2]).all() and (first[2, :, 2] == 0).all()
    with pytest.raises(InputShapeError, match="2 in the selection"):
        apply_selection([cand], selection)
    with pytest.raises(InputShapeError, match="outside"):
        apply_selection(
            [cand, cand], SubjectSelection((np.full(4, 2), np.zeros(4, int)), np.zeros(4))
        )


def test_bad_input_raises_typed_errors() -> None:
    cand = np.full((5, 2, 17, 3), np.nan)
    with pytest.raises(InputShapeError, match="2\\+ cameras"):
        select_across_cameras([cand], CAMS[:1])
    with pytest.raises(InputShapeError, match="2 cameras of candidates, 3 cameras"):
        select_across_cameras([cand, cand], CAMS)
    with pytest.raises(InputShapeError, match="cam1: candidates must be"):
        select_across_cameras([cand, cand[..., :2]], CAMS[:2])
    with pytest.raises(InputShapeError, match="in frames T or keypoints K"):
        select_across_cameras([cand, cand[:4]], CAMS[:2])
    with pytest.raises(InputShapeError, match="cam0: per_camera_choice must be \\(5,\\) ints"):
        select_across_cameras([cand, cand], CAMS[:2], [np.zeros(5), np.zeros(5, int)])
    with pytest.raises(InputShapeError, match="must be in \\[-1, 2\\)"):
        select_across_cameras([cand, cand], CAMS[:2], [np.full(5, 2), np.zeros(5, int)])
    with pytest.raises(ValueError, match="consistent_px"):
        SelectionConfig(consistent_px=0)


def test_empty_and_unpeopled_inputs() -> None:
    empty = select_across_cameras([np.zeros((0, 2, 17, 3))] * 2, CAMS[:2])
    assert [i.shape for i in empty.indices] == [(0,), (0,)] and empty.reprojection_px.shape == (0,)
    nobody = select_across_cameras([np.full((6, 2, 17, 3), np.nan)] * 2, CAMS[:2])
    assert all((i == -1).all() for i in nobody.indices)
    assert np.isnan(nobody.reprojection_px).all()
