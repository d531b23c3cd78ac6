import numpy as np
import pytest

from pipeline.errors import FrameError, InputShapeError
from pipeline.pose.preprocessing import (
    LETTERBOX_PAD,
    apply_affine,
    box_center_scale,
    check_frame,
    crop_transforms,
    fix_aspect_ratio,
    invert_affine,
    letterbox,
    normalize,
    warp_crops,
)
from pipeline.synthetic.pose_scenes import render_disks

INPUT = (192, 256)


def test_box_padding_and_aspect() -> None:
    center, scale = box_center_scale(np.array([[10.0, 20.0, 110.0, 220.0]]))
    np.testing.assert_allclose(center, [[60.0, 120.0]])
    np.testing.assert_allclose(scale, [[125.0, 250.0]])
    np.testing.assert_allclose(fix_aspect_ratio(scale, 0.75), [[187.5, 250.0]])  # widened
    np.testing.assert_allclose(fix_aspect_ratio(np.array([[300.0, 100.0]]), 0.75), [[300.0, 400.0]])
    with pytest.raises(InputShapeError):
        box_center_scale(np.zeros((2, 3)))


def test_affine_round_trip_and_crop_content() -> None:
    boxes = np.array([[100.0, 50.0, 220.0, 300.0], [0.0, 0.0, 640.0, 480.0]])
    center, scale = box_center_scale(boxes)
    mats = crop_transforms(center, fix_aspect_ratio(scale, 0.75), INPUT)
    pts = np.random.default_rng(1).uniform(0, 400, (2, 9, 2))
    np.testing.assert_allclose(apply_affine(invert_affine(mats), apply_affine(mats, pts)), pts)
    np.testing.assert_allclose(apply_affine(mats, center[:, None]), [[[96.0, 128.0]]] * 2)
    # a disk drawn in the frame lands in the crop where the affine says it does
    disk = np.array([[150.3, 120.7]])
    frame = render_disks(disk, np.array([[255, 255, 255]], np.uint8), (640, 480), 6.0)
    crop = warp_crops([frame, frame], mats, INPUT)[0].astype(float).sum(axis=2)
    ys, xs = np.mgrid[: crop.shape[0], : crop.shape[1]]
    bright = crop - crop.min()
    found = np.array([(bright * xs).sum(), (bright * ys).sum()]) / bright.sum()
    np.testing.assert_allclose(found, apply_affine(mats[:1], disk[None])[0, 0], atol=0.1)


def test_normalize_is_rgb_nchw() -> None:
    img = np.zeros((1, 2, 3, 3), np.uint8)
    img[..., 0] = 255  # pure blue in BGR
    mean, std = (1.0, 2.0, 3.0), (2.0, 4.0, 8.0)
    x = normalize(img, mean, std)
    assert x.shape == (1, 3, 2, 3) and x.dtype == np.float32
    np.testing.assert_allclose(x[0, :, 0, 0], [-0.5, -0.5, (255 - 3.0) / 8.0])
    np.testing.assert_allclose(
        normalize(img, mean, std, rgb=False)[0, :, 0, 0], [127.0, -0.5, -0.375]
    )


def test_letterbox_keeps_aspect_top_left() -> None:
    frame = np.full((480, 640, 3), 7, np.uint8)
    canvas, ratio = letterbox(frame, (320, 320))
    assert ratio == 0.5 and canvas.shape == (320, 320, 3)
    assert (canvas[:240] == 7).all() and (canvas[240:] == LETTERBOX_PAD).all()


def test_check_frame_rejects_non_images() -> None:
    with pytest.raises(FrameError, match="frame 3"):
        check_frame(np.zeros((10, 10)), 3)
    with pytest.raises(FrameError, match="uint8"):
        check_frame(np.zeros((10, 10, 3), np.float32), 0)
