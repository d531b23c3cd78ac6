"""The colours of the synthetic subject's keypoint disks: what `pipeline.synthetic.render`
draws and `pipeline.pose.stub.StubDetector` looks for. Here, with the detector, so that the
synthetic package depends on pose and never the other way round.

Each keypoint has a fully saturated colour, HSV ``(hue, 1, 1)``, the hue of keypoint ``k``
being ``18 deg * HUE_INDEX[k]``; the order is permuted so that keypoints that come close on
the body (heel/ankle/toes, hips/wrists, left/right feet) are at least 90 deg apart in hue.
"""

from __future__ import annotations

import colorsys
from typing import Final

import numpy as np

N_HUES: Final[int] = 20
#: Hue slot (of N_HUES, 18 deg apart) of each keypoint, in KEYPOINTS order.
HUE_INDEX: Final[tuple[int, ...]] = (
    10, 19, 4, 9, 17, 2, 12, 7, 15, 0, 14, 5, 18, 8, 13, 3, 11, 1, 16, 6,
)  # fmt: skip


def _palette() -> np.ndarray:
    rgb = [colorsys.hsv_to_rgb(i / N_HUES, 1.0, 1.0) for i in HUE_INDEX]
    out = np.round(np.array(rgb)[:, ::-1] * 255).astype(np.uint8)
    out.setflags(write=False)
    return out


#: ``(20, 3)`` BGR uint8 colour of each keypoint's disk, in KEYPOINTS order.
PALETTE_BGR: Final[np.ndarray] = _palette()
