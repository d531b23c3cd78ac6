import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import KeypointFileError, UnknownLayoutError
from pipeline.pose.keypoint_files import (
    inspect_keypoints_npz,
    read_keypoints_npz,
    read_openpose_json,
    write_keypoints_npz,
)
from pipeline.pose.layouts import BODY_25, BODY_25B, COCO_WHOLEBODY_133, HALPE_26, Layout
from pipeline.pose.result import PoseResult


def person(k: int, cx: float, scale: float, rng: np.random.Generator) -> np.ndarray:
    xy = rng.uniform(-1, 1, (k, 2)) * scale * [30, 90] + [cx, 300]
    if k == 25:  # BODY_25's neck and mid-hip are its shoulders' and hips' midpoints
        xy[1], xy[8] = (xy[2] + xy[5]) / 2, (xy[9] + xy[12]) / 2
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
    with pytest.raises(KeypointFileError, match="no \\*.json"):
        read_openpose_json(tmp_path)
    (tmp_path / "a_0_keypoints.json").write_text('{"people": []}')
    with pytest.raises(KeypointFileError, match="pass the layout"):
        read_openpose_json(tmp_path)
    assert read_openpose_json(tmp_path, layout="halpe-26").n_frames == 1
    (tmp_path / "a_1_keypoints.json").write_text("{not json")
    with pytest.raises(KeypointFileError, match="a_1_keypoints.json"):
        read_openpose_json(tmp_path, layout="halpe-26")


#: A standing person, 2D pixels (x right, y down), by keypoint name.
_STANDING = {
    "Nose": (500, 200), "LEye": (510, 190), "REye": (490, 190), "LEar": (525, 195),
    "REar": (475, 195), "LShoulder": (560, 280), "RShoulder": (440, 280), "LElbow": (580, 400),
    "RElbow": (420, 400), "LWrist": (590, 510), "RWrist": (410, 510), "LHip": (540, 540),
    "RHip": (460, 540), "LKnee": (545, 720), "RKnee": (455, 720), "LAnkle": (548, 890),
    "RAnkle": (452, 890), "UpperNeck": (500, 240), "HeadTop": (500, 140),
    "LBigToe": (560, 930), "LSmallToe": (575, 925), "LHeel": (540, 905),
    "RBigToe": (440, 930), "RSmallToe": (425, 925), "RHeel": (460, 905),
}  # fmt: skip


def _standing(layout: Layout, rng: np.random.Generator, shift: float) -> np.ndarray:
    pts = dict(_STANDING)
    pts["Neck"] = tuple(np.mean([pts["LShoulder"], pts["RShoulder"]], axis=0) + (0, -4))
    pts["MidHip"] = tuple(np.mean([pts["LHip"], pts["RHip"]], axis=0) + (0, 3))
    xy = np.array([pts[n] for n in layout.names], float) + rng.normal(0, 3, (25, 2)) + shift
    return np.concatenate([xy, rng.uniform(0.6, 1.0, (25, 1))], axis=1)


@pytest.mark.parametrize("layout", [BODY_25, BODY_25B], ids=lambda x: x.name)
def test_other_names_ordered_by_last_number_and_body25_variant(
    tmp_path: Path, layout: Layout
) -> None:
    """Pose2Sim's ``Static_cam_01.00012.json`` naming: the camera's 01 is not the frame
    number; BODY_25 and BODY_25B (both 25 keypoints) are told apart by their points."""
    rng = np.random.default_rng(4)
    frames = [_standing(layout, rng, 2.0 * t) for t in range(12)]
    for t, kp in enumerate(frames):
        data = {"people": [{"pose_keypoints_2d": kp.ravel().tolist()}]}
        (tmp_path / f"Static_cam_01.{t:05d}.json").write_text(json.dumps(data))
    result = read_openpose_json(tmp_path)
    assert result.layout is layout and result.n_frames == 12
    for t in (0, 9, 10, 11):
        np.testing.assert_allclose(result.keypoints[t], frames[t])


def test_frame_numbers_must_order_the_files(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    body = json.dumps({"people": [{"pose_keypoints_2d": person(26, 300, 1, rng).ravel().tolist()}]})
    (tmp_path / "x_keypoints.json").write_text(body)
    assert read_openpose_json(tmp_path).n_frames == 1  # one file needs no number
    (tmp_path / "cam01_000123.json").write_text(body)
    with pytest.raises(KeypointFileError, match="x_keypoints.json has no frame number"):
        read_openpose_json(tmp_path)
    (tmp_path / "x_keypoints.json").unlink()
    (tmp_path / "cam02_000123.json").write_text(body)
    with pytest.raises(KeypointFileError, match="both end in frame number 123"):
        read_openpose_json(tmp_path)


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


def test_inspect_npz_by_its_headers(tmp_path: Path) -> None:
    rng = np.random.default_rng(6)
    kp = np.stack([person(26, 300, 1.0, rng) for _ in range(7)])
    write_keypoints_npz(tmp_path / "k.npz", PoseResult(kp, HALPE_26, "test", fps=50.0))
    summary = inspect_keypoints_npz(tmp_path / "k.npz")
    assert (summary.layout, summary.n_frames, summary.fps) == (HALPE_26, 7, 50.0)
    np.savez(tmp_path / "bad.npz", keypoints=kp[..., :2], layout=np.str_("halpe-26"))
    with pytest.raises(KeypointFileError, match=r"\(7, 26, 2\); halpe-26 needs"):
        inspect_keypoints_npz(tmp_path / "bad.npz")
    np.savez(tmp_path / "nolayout.npz", keypoints=kp)
    with pytest.raises(KeypointFileError, match="lacks layout"):
        inspect_keypoints_npz(tmp_path / "nolayout.npz")
