import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.pose.errors import KeypointFileError, UnknownLayoutError
from pipeline.pose.keypoint_files import (
    read_keypoints_npz,
    read_openpose_json,
    write_keypoints_npz,
)
from pipeline.pose.layouts import BODY_25, COCO_WHOLEBODY_133, HALPE_26, Layout
from pipeline.pose.result import PoseResult


def person(k: int, cx: float, scale: float, rng: np.random.Generator) -> np.ndarray:
    xy = rng.uniform(-1, 1, (k, 2)) * scale * [30, 90] + [cx, 300]
    return np.concatenate([xy, rng.uniform(0.5, 1.0, (k, 1))], axis=1)


def write_frame(directory: Path, index: int, people: list[np.ndarray]) -> None:
    data = {"version": 1.3, "people": [{"pose_keypoints_2d": p.ravel().tolist()} for p in people]}
    (directory / f"cam1_{index:012d}_keypoints.json").write_text(json.dumps(data))


def test_openpose_body25_with_bystander_and_gaps(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    subject = [person(25, 400 + 3 * t, 1.0, rng) for t in range(12)]
    subject[4][7] = 0.0  # OpenPose writes an undetected keypoint as 0, 0, 0
    for t in range(12):
        people = [] if t == 6 else [subject[t]]
        if t != 6:
            people.insert(t % 2, person(25, 100, 0.6, rng))  # smaller bystander, any order
        write_frame(tmp_path, t, people)
    result = read_openpose_json(tmp_path, fps=30.0)
    assert result.layout is BODY_25 and result.n_frames == 12 and result.fps == 30.0
    for t in (0, 3, 10, 11):  # frame 10 sorts after frame 9, not after frame 1
        np.testing.assert_allclose(result.keypoints[t], subject[t])
    assert np.isnan(result.keypoints[4, 7, :2]).all() and result.keypoints[4, 7, 2] == 0
    assert np.isnan(result.keypoints[6, :, :2]).all()


@pytest.mark.parametrize("layout", [HALPE_26, COCO_WHOLEBODY_133], ids=lambda x: x.name)
def test_openpose_layout_from_length(tmp_path: Path, layout: Layout) -> None:
    rng = np.random.default_rng(1)
    write_frame(tmp_path, 0, [person(layout.n_keypoints, 300, 1.0, rng)])
    assert read_openpose_json(tmp_path).layout is layout
    with pytest.raises(KeypointFileError, match="should hold 75 numbers"):
        read_openpose_json(tmp_path, layout="body-25")


def test_openpose_errors(tmp_path: Path) -> None:
    with pytest.raises(KeypointFileError, match="no \\*_keypoints.json"):
        read_openpose_json(tmp_path)
    (tmp_path / "a_0_keypoints.json").write_text('{"people": []}')
    with pytest.raises(KeypointFileError, match="pass the layout"):
        read_openpose_json(tmp_path)
    assert read_openpose_json(tmp_path, layout="halpe-26").n_frames == 1
    (tmp_path / "a_1_keypoints.json").write_text("{not json")
    with pytest.raises(KeypointFileError, match="a_1_keypoints.json"):
        read_openpose_json(tmp_path, layout="halpe-26")


def test_npz_round_trip(tmp_path: Path) -> None:
    kp = person(26, 200, 1.0, np.random.default_rng(2))[None].repeat(5, axis=0)
    kp[2, 3] = (np.nan, np.nan, 0.0)
    path = tmp_path / "cam0.npz"
    write_keypoints_npz(path, PoseResult(kp, HALPE_26, "test", fps=60.0))
    back = read_keypoints_npz(path)
    np.testing.assert_array_equal(back.keypoints, kp)
    assert back.layout is HALPE_26 and back.fps == 60.0
    assert not list(tmp_path.glob(".*tmp"))


def test_npz_multi_person_selects_subject(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    big = np.stack([person(26, 400 + t, 1.0, rng) for t in range(6)])
    small = np.stack([person(26, 100, 0.5, rng) for _ in range(6)])
    both = np.stack([small, big], axis=1)  # (T, P, K, 3), subject second
    both[3, 0] = np.nan  # the bystander is absent in frame 3
    np.savez(tmp_path / "multi.npz", keypoints=both, layout="halpe-26")
    np.testing.assert_allclose(read_keypoints_npz(tmp_path / "multi.npz").keypoints, big)


def test_npz_errors(tmp_path: Path) -> None:
    np.savez(tmp_path / "a.npz", keypoints=np.zeros((3, 26, 3)))
    with pytest.raises(KeypointFileError, match="lacks layout"):
        read_keypoints_npz(tmp_path / "a.npz")
    np.savez(tmp_path / "b.npz", keypoints=np.zeros((3, 17, 3)), layout="halpe-26")
    with pytest.raises(KeypointFileError, match=r"\(T, 26, 3\)"):
        read_keypoints_npz(tmp_path / "b.npz")
    np.savez(tmp_path / "c.npz", keypoints=np.zeros((3, 17, 3)), layout="mpii")
    with pytest.raises(UnknownLayoutError):
        read_keypoints_npz(tmp_path / "c.npz")
    (tmp_path / "d.npz").write_text("nope")
    with pytest.raises(KeypointFileError, match="cannot read"):
        read_keypoints_npz(tmp_path / "d.npz")
