import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import KeypointFileError, UnknownLayoutError
from pipeline.pose.keypoint_files import (
    MAX_FRAMES,
    KeypointLimitError,
    inspect_keypoints_npz,
    openpose_frames,
    read_keypoints_npz,
    read_openpose_json,
    require_detections,
    write_keypoints_npz,
)
from pipeline.pose.keypoint_zip import ZipLimits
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


def _npy(
    array: np.ndarray | None = None, *, header: dict | None = None, data: bytes = b""
) -> bytes:
    """An .npy member: an array's, or a header that claims anything followed by ``data``."""
    buffer = io.BytesIO()
    if array is not None:
        np.lib.format.write_array(buffer, array, allow_pickle=False)
    else:
        np.lib.format.write_array_header_1_0(buffer, header)
        buffer.write(data)
    return buffer.getvalue()


def _npz(path: Path, **members: bytes) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(f"{name}.npy", data)
    return path


def test_a_header_that_claims_a_billion_frames_allocates_nothing(tmp_path: Path) -> None:
    """6.7 kB claiming (1e9, 25, 3) was stored as 1e9 frames and took a worker down asking
    for 559 GiB; the header must agree with the bytes stored before anything is loaded."""
    claim = {"descr": "<f8", "fortran_order": False, "shape": (10**9, 25, 3)}
    path = _npz(
        tmp_path / "forged.npz",
        keypoints=_npy(header=claim, data=bytes(4800)),
        layout=_npy(np.array("body-25")),
    )
    assert path.stat().st_size < 10_000
    for read in (inspect_keypoints_npz, read_keypoints_npz):
        with pytest.raises(KeypointFileError, match=r"declares float64 \(1000000000, 25, 3\)"):
            read(path)
    # A layout (or fps) that claims to be huge is refused the same way, before it is loaded.
    big = {"descr": "<U7", "fortran_order": False, "shape": (10**9,)}
    lies = _npz(
        tmp_path / "layout.npz", keypoints=_npy(np.zeros((3, 25, 3))), layout=_npy(header=big)
    )
    with pytest.raises(KeypointFileError, match="layout.npy's header declares"):
        read_keypoints_npz(lies)
    many = _npz(
        tmp_path / "layouts.npz",
        keypoints=_npy(np.zeros((3, 25, 3))),
        layout=_npy(np.array(["body-25"] * 1000)),
    )
    with pytest.raises(KeypointFileError, match=r"\(1000,\); it must be one value"):
        inspect_keypoints_npz(many)


def test_frames_are_capped_as_a_json_zip_is(tmp_path: Path) -> None:
    """300,000 frames in 175 kB (180 MB inflated) was accepted; a JSON zip stops at 100,000."""
    assert ZipLimits().max_members == MAX_FRAMES == 100_000
    np.savez_compressed(
        tmp_path / "long.npz", keypoints=np.zeros((300_000, 25, 3)), layout=np.str_("body-25")
    )
    assert (tmp_path / "long.npz").stat().st_size < 200_000
    with pytest.raises(KeypointLimitError, match="300,000 frames, over the limit of 100,000"):
        read_keypoints_npz(tmp_path / "long.npz")
    edge = np.zeros((MAX_FRAMES, 17, 3), np.uint8)  # integer pixels are numbers too
    np.savez(tmp_path / "edge.npz", keypoints=edge, layout="coco-17")
    assert inspect_keypoints_npz(tmp_path / "edge.npz").n_frames == MAX_FRAMES


def test_missing_and_absurd_keypoints_are_named(tmp_path: Path) -> None:
    np.savez(tmp_path / "nan.npz", keypoints=np.full((40, 26, 3), np.nan), layout="halpe-26")
    inspect_keypoints_npz(tmp_path / "nan.npz")  # headers alone cannot tell
    with pytest.raises(KeypointFileError, match="no keypoint is present in any of its 40 frames"):
        inspect_keypoints_npz(tmp_path / "nan.npz", scan_values=True)
    kp = person(26, 200, 1.0, np.random.default_rng(4))[None].repeat(40, axis=0)
    kp[7, 3, :2] = 1e300
    np.savez(tmp_path / "huge.npz", keypoints=kp, layout="halpe-26")
    for read in (lambda p: inspect_keypoints_npz(p, scan_values=True), read_keypoints_npz):
        with pytest.raises(
            KeypointFileError, match=r"huge.npz: keypoint coordinates reach 1e\+300"
        ):
            read(tmp_path / "huge.npz")
    kp[7, 3, 2] = 0.0  # a missing keypoint's coordinates are never used
    np.savez(tmp_path / "ok.npz", keypoints=kp, layout="halpe-26")
    assert inspect_keypoints_npz(tmp_path / "ok.npz", scan_values=True).n_present == 40 * 26 - 1
    assert np.isnan(read_keypoints_npz(tmp_path / "ok.npz").keypoints[7, 3, 0])
    frame = kp[0].copy()
    frame[0, 0] = -2e5
    with pytest.raises(KeypointFileError, match="reach 2e"):
        openpose_frames([[frame.ravel().tolist()]], ["f.json"], "cam0_json")


def test_values_are_scanned_in_either_memory_order(tmp_path: Path) -> None:
    """An array saved from a transposed (Fortran-ordered) buffer keeps x, y and confidence in
    three blocks; the chunked scan pairs them as numpy.load does."""
    rng = np.random.default_rng(5)
    kp = rng.uniform(0, 1000, (2_600, 2, 26, 3))  # two people, over two 65,536-triple chunks
    kp[..., 2] = np.where(rng.uniform(size=kp.shape[:3]) < 0.3, 0.0, 0.8)
    kp[11, 1, 4] = (np.nan, 5.0, 0.9)
    present = int(((kp[..., 2] > 0) & np.isfinite(kp[..., :2]).all(axis=-1)).sum())
    for name, array in (("c", kp), ("f", np.asfortranarray(kp))):
        np.savez(tmp_path / f"{name}.npz", keypoints=array, layout="halpe-26")
        assert (
            inspect_keypoints_npz(tmp_path / f"{name}.npz", scan_values=True).n_present == present
        )
    kp[2_599, 1, 25] = (3e5, 1.0, 0.5)  # in the last chunk
    np.savez(tmp_path / "f.npz", keypoints=np.asfortranarray(kp), layout="halpe-26")
    with pytest.raises(KeypointFileError, match="reach 3e"):
        inspect_keypoints_npz(tmp_path / "f.npz", scan_values=True)


def test_a_camera_that_sees_nobody_is_named() -> None:
    empty = np.full((12, 26, 3), np.nan)
    empty[..., 2] = 0.0
    with pytest.raises(KeypointFileError, match="camera cam2: no person is found in any of the 12"):
        require_detections(PoseResult(empty, HALPE_26, "v"), "cam2", "its video v.mp4")
    empty[5, 0] = (10.0, 10.0, 0.5)
    require_detections(PoseResult(empty, HALPE_26, "v"), "cam2", "its video v.mp4")
