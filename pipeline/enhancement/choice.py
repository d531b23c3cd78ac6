"""Which enhancer a run uses: the one rule for ``enhancer.model`` = ``auto``, by the 2D layout
of the trial's keypoints. The enhancement step applies it to the layout the pose step gave; the
service applies it when a run is submitted (`pipeline.pose.source_layout` says the layout
beforehand), so the run names its enhancer from the start. Light: no onnxruntime.
"""

from __future__ import annotations

import logging

from models.registry import load_registry
from pipeline.stage_configs import AUTO_ENHANCER, DEFAULT_ENHANCER, DEFAULT_ENHANCERS

log = logging.getLogger(__name__)


def default_enhancer(layout: str | None = None) -> str:
    """The default enhancer for keypoints of a 2D pose ``layout`` (pipeline.pose.layouts
    names): DEFAULT_ENHANCERS' measured choice when it is installed, else DEFAULT_ENHANCER
    (also for None or a layout not in DEFAULT_ENHANCERS)."""
    chosen = DEFAULT_ENHANCERS.get(layout, DEFAULT_ENHANCER) if layout else DEFAULT_ENHANCER
    if chosen != DEFAULT_ENHANCER and not load_registry().get(chosen, "enhancer").installed():
        log.warning(
            "%s's default enhancer %s is not installed; using %s", layout, chosen, DEFAULT_ENHANCER
        )
        return DEFAULT_ENHANCER
    return chosen


def resolve_enhancer(name: str, layout: str | None = None) -> str:
    """The enhancer that ``enhancer.model`` = ``name`` runs on keypoints of ``layout``:
    ``name`` itself, or for AUTO_ENHANCER :func:`default_enhancer` of the layout."""
    return default_enhancer(layout) if name == AUTO_ENHANCER else name
