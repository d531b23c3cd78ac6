"""A zipped OpenPose JSON folder, read safely in memory."""

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import KeypointFileError
from pipeline.pose.keypoint_files import read_openpose_json
from pipeline.pose.keypoint_zip import ZipLimits, inspect_openpose_zip, read_openpose_zip
from pipeline.pose.layouts import HALPE_26


def _frames(n: int) -> list[bytes]:
    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        kp = np.c_[rng.uniform(100, 900, (26, 2)), rng.uniform(0.5, 1, 26)]
        out.append(json.dumps({"people": [{"pose_keypoints_2d": kp.ravel().tolist()}]}).encode())
    return out


def _zip(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def test_zip_reads_like_the_folder(tmp_path: Path) -> None:
    frames = _frames(12)
    folder = tmp_path / "cam01_json"
    folder.mkdir()
    members = {}
    for t, data in enumerate(frames):
        (folder / f"cam01_{t:06d}.json").write_bytes(data)
        members[f"cam01_json/cam01_{t:06d}.json"] = data
    members["cam01_json/"] = b""  # a directory entry
    members["__MACOSX/cam01_json/._cam01_000000.json"] = b"\x00\x05\x16\x07"
    members["cam01_json/README.txt"] = b"made by rtmlib"
    zipped = read_openpose_zip(_zip(tmp_path / "k.zip", members), fps=30.0)
    folder_read = read_openpose_json(folder)
    assert zipped.layout is HALPE_26 and zipped.n_frames == 12 and zipped.fps == 30.0
    np.testing.assert_array_equal(zipped.keypoints, folder_read.keypoints)


@pytest.mark.parametrize(
    ("members", "message"),
    [
        ({"../evil.json": b"{}"}, "points outside its folder"),
        ({"/etc/x.json": b"{}"}, "points outside its folder"),
        ({"a\\..\\b.json": b"{}"}, "points outside its folder"),
        ({"a/1.json": b"{}", "b/2.json": b"{}"}, "2 folders"),
        ({"notes.txt": b"x"}, "no .json"),
        ({"1.json": b"[1, 2]"}, "not an OpenPose keypoint file"),
    ],
)
def test_zip_refuses_what_is_not_one_folder(tmp_path: Path, members: dict, message: str) -> None:
    with pytest.raises(KeypointFileError, match=message):
        read_openpose_zip(_zip(tmp_path / "k.zip", members))


def test_zip_limits_stop_bombs(tmp_path: Path) -> None:
    limits = ZipLimits(max_members=5, max_member_bytes=64 * 1024, max_total_bytes=128 * 1024)
    bomb = b'{"people": []' + b" " * (1024 * 1024) + b"}"  # 1 MiB that deflates to ~1 kB
    path = _zip(tmp_path / "bomb.zip", {"0.json": bomb})
    assert path.stat().st_size < 10_000
    with pytest.raises(KeypointFileError, match="inflates past its limits"):
        read_openpose_zip(path, layout="halpe-26", limits=limits)
    many = _zip(tmp_path / "many.zip", {f"{i}.json": b'{"people": []}' for i in range(6)})
    with pytest.raises(KeypointFileError, match="6 files, over the limit of 5"):
        read_openpose_zip(many, layout="halpe-26", limits=limits)
    (tmp_path / "not.zip").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(KeypointFileError, match="not a readable zip"):
        read_openpose_zip(tmp_path / "not.zip")


def test_zip_whose_header_lies_about_its_size(tmp_path: Path) -> None:
    """A member whose central directory declares less than it inflates to."""
    path = _zip(tmp_path / "liar.zip", {"0.json": b'{"people": []' + b" " * 200_000 + b"}"})
    raw = bytearray(path.read_bytes())
    cd = raw.rfind(b"PK\x01\x02")  # central directory entry: uncompressed size at +24
    raw[cd + 24 : cd + 28] = (100).to_bytes(4, "little")
    lh = raw.find(b"PK\x03\x04")  # local header: uncompressed size at +22
    raw[lh + 22 : lh + 26] = (100).to_bytes(4, "little")
    path.write_bytes(bytes(raw))
    limits = ZipLimits(max_member_bytes=64 * 1024)
    with pytest.raises(KeypointFileError, match="inflates past its limit|not a readable zip"):
        read_openpose_zip(path, layout="halpe-26", limits=limits)


def test_inspect_checks_the_members_and_samples_the_first_frames(tmp_path: Path) -> None:
    members = {f"cam/{t:06d}.json": data for t, data in enumerate(_frames(30))}
    members["cam/000030.json"] = b'{"people": []}'
    frames, layout = inspect_openpose_zip(_zip(tmp_path / "k.zip", members))
    assert (frames, layout) == (31, HALPE_26)
    with pytest.raises(KeypointFileError, match="points outside its folder"):
        inspect_openpose_zip(_zip(tmp_path / "bad.zip", {"../1.json": b"{}"}))
    with pytest.raises(KeypointFileError, match="nobody is detected in any of its 1 frames"):
        inspect_openpose_zip(_zip(tmp_path / "empty.zip", {"1.json": b'{"people": []}'}))
