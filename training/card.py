"""The model card (``card.json``) shipped beside an enhancer's ONNX files."""

from __future__ import annotations

import json
import platform
from datetime import UTC, datetime
from pathlib import Path

import torch

from pipeline.markers import DEFAULT_FEATURES, feature_set

CMU_CREDIT = (
    "Motion capture data from the CMU Graphics Lab Motion Capture Database (mocap.cs.cmu.edu); "
    "the database was created with funding from NSF EIA-0196217."
)


def data_summary(dataset: dict) -> dict:
    """Sources, hours and subjects of a dataset.json, without the per-clip list."""
    clips = [c for s in dataset["shards"] for c in s["clips"]]
    by_source: dict[str, float] = {}
    by_placement: dict[str, float] = {}
    rate = dataset["config"]["rate_hz"]
    for c in clips:
        hours = c["frames"] / rate / 3600.0
        by_source[c["source"]] = by_source.get(c["source"], 0.0) + hours
        p = c.get("placement", "none")
        by_placement[p] = by_placement.get(p, 0.0) + hours
    c3d = sorted({Path(c["name"]).name for c in clips if c["source"] == "c3d"})
    subjects = {s["split"]: 0 for s in dataset["shards"]}
    for s in dataset["shards"]:
        subjects[s["split"]] += 1
    return {
        "hours": dataset["hours"],
        "hours_by_source": by_source,
        "hours_by_placement": by_placement,
        "frames_by_split": dataset["frames"],
        "base_subjects_by_split": subjects,
        "c3d_files": c3d,
        "config": dataset["config"],
    }


def build_card(
    name: str,
    version: str,
    preset: str,
    dataset: dict,
    parts: dict,
    metrics: dict,
    features: str = DEFAULT_FEATURES,
) -> dict:
    """``features``: the body's feature set (pipeline.markers.FEATURE_SETS); the contract's
    widths follow from it."""
    summary = data_summary(dataset)
    body_in = 3 * len(feature_set(features)) + 2
    uses_cmu = bool(summary["c3d_files"])
    return {
        "name": name,
        "version": version,
        "kind": "enhancer",
        "license": "Apache-2.0",
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "preset": preset,
        "features": features,
        "contract": {
            "body": {"input": f"[batch, time, {body_in}]", "output": "[batch, time, 105]"},
            "arm": {"input": "[batch, time, 23]", "output": "[batch, time, 24]"},
            "normalization": "keypoints minus hip midpoint, / height; + height, mass; "
            "standardized with mean.npy/std.npy; output x height + hip midpoint",
        },
        "data": {
            **summary,
            "held_out": "benchmarks.accuracy seeds >= 1000000 never used",
            "augmentation": "6 vertical + 2 random 3D rotations per window, 18 mm keypoint "
            "noise, short dropouts filled like the runtime, a few left/right swaps; keypoint "
            "placements per rendered clip (training.placement: ours, v0.3's fitted one, or "
            "random per-keypoint offsets up to 4 cm in segment frames)",
        },
        "parts": parts,
        "metrics": metrics,
        "credits": [CMU_CREDIT] if uses_cmu else [],
        "software": {"torch": torch.__version__, "python": platform.python_version()},
    }


def write_card(path: Path | str, card: dict) -> Path:
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(card, indent=1, default=str) + "\n")
    tmp.replace(path)
    return path
