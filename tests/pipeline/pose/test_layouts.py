import numpy as np
import pytest

from pipeline.errors import InputShapeError, NoFootKeypointsError, UnknownLayoutError
from pipeline.markers import KEYPOINTS
from pipeline.pose.layouts import (
    BLAZEPOSE_33,
    BODY_25,
    BODY_25B,
    COCO_17,
    COCO_WHOLEBODY_133,
    FOOT_KEYPOINTS,
    HALPE_26,
    LAYOUTS,
    Layout,
    get_layout,
    layout_for_count,
    require_feet,
    to_markerflow,
)

J = {name: i for i, name in enumerate(KEYPOINTS)}


def test_native_orders() -> None:
    assert [lay.n_keypoints for lay in LAYOUTS.values()] == [133, 26, 25, 25, 17, 35]
    assert BODY_25.names[1] == "Neck" and BODY_25.names[8] == "MidHip"
    assert BODY_25.names[11] == "RAnkle" and BODY_25.names[24] == "RHeel"
    assert HALPE_26.names[18] == "Neck" and HALPE_26.names[19] == "Hip"
    assert HALPE_26.names[20:26] == (
        "LBigToe", "RBigToe", "LSmallToe", "RSmallToe", "LHeel", "RHeel"
    )  # fmt: skip
    assert COCO_WHOLEBODY_133.names[:17] == COCO_17.names
    assert COCO_WHOLEBODY_133.names[17] == "LBigToe" and COCO_WHOLEBODY_133.names[22] == "RHeel"
    assert COCO_WHOLEBODY_133.names[23] == "Face0" and COCO_WHOLEBODY_133.names[90] == "Face67"
    assert COCO_WHOLEBODY_133.names[91] == "LHandRoot"
    assert COCO_WHOLEBODY_133.names[112] == "RHandRoot"
    assert COCO_17.names[5:7] == ("LShoulder", "RShoulder")
    # MediaPipe's order: 11/12 shoulders, 23/24 hips, 31/32 foot index; then the derived toes
    assert BLAZEPOSE_33.names[11:13] == ("LShoulder", "RShoulder")
    assert BLAZEPOSE_33.names[23:25] == ("LHip", "RHip")
    assert BLAZEPOSE_33.names[29:35] == (
        "LHeel", "RHeel", "LFootIndex", "RFootIndex", "RSmallToe", "LSmallToe"
    )  # fmt: skip

    # BODY_25B (OpenPose's poseParameters, Pose2Sim's skeletons.BODY_25B ids).
    assert BODY_25B.names[:17] == COCO_17.names
    assert BODY_25B.names[17:19] == ("UpperNeck", "HeadTop")
    assert BODY_25B.names[19:] == (
        "LBigToe", "LSmallToe", "LHeel", "RBigToe", "RSmallToe", "RHeel"
    )  # fmt: skip


def test_blazepose_maps_foot_index_to_big_toe_and_marks_small_toes_derived() -> None:
    kp = np.zeros((1, 35, 3))
    kp[..., 0] = np.arange(35)
    kp[..., 2] = 0.8
    out = to_markerflow(kp, BLAZEPOSE_33)[0]
    assert out[J["RBigToe"], 0] == 32 and out[J["LBigToe"], 0] == 31  # foot_index
    assert out[J["RSmallToe"], 0] == 33 and out[J["LSmallToe"], 0] == 34
    assert out[J["midHip"], 0] == pytest.approx(23.5)
    assert BLAZEPOSE_33.has_feet
    derived = dict(BLAZEPOSE_33.derived)
    assert (
        set(derived) == {"RSmallToe", "LSmallToe"}
        and "derived, not detected" in derived["RSmallToe"]
    )
    assert get_layout("blazepose") is BLAZEPOSE_33 and layout_for_count(35) is BLAZEPOSE_33


def test_body25b_neck_is_the_shoulders_midpoint_and_it_has_feet() -> None:
    """Its keypoint 17 is the upper neck, above the enhancer's neck: not taken as ``Neck``."""
    assert BODY_25B.sources[J["Neck"]] == (6, 5)
    assert BODY_25B.sources[J["RHeel"]] == (24,) and BODY_25B.sources[J["LBigToe"]] == (19,)
    assert BODY_25B.has_feet and get_layout("BODY_25B") is BODY_25B


@pytest.mark.parametrize("layout", list(LAYOUTS.values()), ids=list(LAYOUTS))
def test_flip_pairs_mirror_sides(layout: Layout) -> None:
    perm = layout.flip_indices()
    np.testing.assert_array_equal(perm[perm], np.arange(layout.n_keypoints))
    for a, b in layout.flip_pairs:
        na, nb = layout.names[a], layout.names[b]
        if na.startswith("Face"):
            continue
        assert {na[0], nb[0]} == {"L", "R"} and na[1:] == nb[1:]


def test_wholebody_flip_pairs_include_face_and_hands() -> None:
    pairs = set(COCO_WHOLEBODY_133.flip_pairs)
    assert (23 + 0, 23 + 16) in pairs and (23 + 36, 23 + 45) in pairs  # jaw, eye corners
    assert (91, 112) in pairs and (17, 20) in pairs
    assert len(pairs) == 8 + 3 + 29 + 21  # body, feet, face, hands


def test_coco17_neck_and_midhip_are_derived_and_feet_missing() -> None:
    kp = np.zeros((2, 17, 3))
    kp[..., 2] = 0.9
    kp[:, 5] = (10.0, 20.0, 0.8)  # LShoulder
    kp[:, 6] = (30.0, 24.0, 0.6)  # RShoulder
    kp[:, 11] = (12.0, 60.0, 0.7)  # LHip
    kp[:, 12] = (28.0, 64.0, 0.5)  # RHip
    out = to_markerflow(kp, COCO_17)
    assert out.shape == (2, 20, 3)
    np.testing.assert_allclose(out[0, J["Neck"]], (20.0, 22.0, 0.6))
    np.testing.assert_allclose(out[0, J["midHip"]], (20.0, 62.0, 0.5))
    np.testing.assert_allclose(out[0, J["RShoulder"]], (30.0, 24.0, 0.6))
    for name in FOOT_KEYPOINTS:
        assert np.isnan(out[:, J[name], :2]).all() and (out[:, J[name], 2] == 0).all()
    assert not COCO_17.has_feet


def test_coco17_no_feet_is_a_typed_error() -> None:
    with pytest.raises(NoFootKeypointsError, match="no foot keypoints.*body model cannot run"):
        require_feet(COCO_17)
    for layout in (COCO_WHOLEBODY_133, HALPE_26, BODY_25):
        assert layout.has_feet
        require_feet(layout)


@pytest.mark.parametrize("layout", [BODY_25, HALPE_26, COCO_WHOLEBODY_133], ids=lambda x: x.name)
def test_named_keypoints_map_through(layout: Layout) -> None:
    rng = np.random.default_rng(0)
    kp = np.concatenate(
        [rng.uniform(0, 100, (3, layout.n_keypoints, 2)), np.full((3, layout.n_keypoints, 1), 0.9)],
        axis=-1,
    )
    out = to_markerflow(kp, layout)
    names = list(layout.names)
    for j, target in enumerate(KEYPOINTS):
        if target == "midHip":
            want = 0.5 * (kp[:, names.index("RHip"), :2] + kp[:, names.index("LHip"), :2])
        elif target not in names:  # whole-body has no neck: mid-shoulder
            assert target == "Neck"
            want = 0.5 * (kp[:, names.index("RShoulder"), :2] + kp[:, names.index("LShoulder"), :2])
        else:
            want = kp[:, names.index(target), :2]
        np.testing.assert_allclose(out[:, j, :2], want)


def test_nan_source_makes_derived_point_missing() -> None:
    kp = np.ones((1, 17, 3))
    kp[0, 6, :2] = np.nan
    out = to_markerflow(kp, COCO_17)
    assert np.isnan(out[0, J["Neck"], :2]).all() and out[0, J["Neck"], 2] == 0
    assert np.isfinite(out[0, J["LShoulder"], :2]).all()


def test_shape_and_name_errors() -> None:
    with pytest.raises(InputShapeError, match=r"\(\.\.\., 17, 3\)"):
        to_markerflow(np.zeros((4, 26, 3)), COCO_17)
    assert get_layout("COCO_133") is COCO_WHOLEBODY_133
    assert get_layout("halpe26") is HALPE_26 and get_layout("BODY_25") is BODY_25
    with pytest.raises(UnknownLayoutError, match="coco-wholebody-133"):
        get_layout("mpii")
    assert layout_for_count(26) is HALPE_26
    with pytest.raises(UnknownLayoutError, match="pass the layout"):
        layout_for_count(18)
