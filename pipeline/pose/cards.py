"""Registered 2D pose and person-detector models: one card.json beside each model.onnx.

Pose models live at ``assets_root()/pose/<name>/<version>/``, person detectors at
``assets_root()/person-detector/<name>/<version>/``. Registering one copies the file in
(temporary name, then rename), records its sha256, and checks the ONNX signature against
what the card declares. Nothing is downloaded: a missing model is an error saying how to
register one.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Final, Literal, TypeVar

from models.registry import assets_root, load_registry, sha256_of
from pipeline.errors import PoseModelError
from pipeline.pose.layouts import get_layout

#: "blazepose": MediaPipe's BlazePose landmark model (regressed landmarks, a heatmap and a
#: presence flag; see pipeline.pose.blazepose), run with its own person detector.
PoseOutput = Literal["heatmap", "simcc", "blazepose"]
DetectorOutput = Literal["dets", "boxes-scores", "blazepose-ssd"]
POSE_KIND: Final = "pose"
DETECTOR_KIND: Final = "person-detector"
#: ImageNet statistics in RGB order, as mmpose's RTMPose/HRNet configs use.
IMAGENET_MEAN: Final = (123.675, 116.28, 103.53)
IMAGENET_STD: Final = (58.395, 57.12, 57.375)
MODEL_FILE: Final = "model.onnx"
CARD_FILE: Final = "card.json"
ADD_POSE_HINT: Final = (
    "register one with: markerflow models add-pose PATH --layout coco-wholebody-133 "
    "--name NAME [--input-size 288x384] [--output heatmap|simcc]"
)
ADD_DETECTOR_HINT: Final = (
    "register one with: markerflow models add-detector PATH --name NAME "
    "[--input-size 640x640] [--score-threshold 0.5]"
)
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


@dataclass(frozen=True)
class PoseModelCard:
    """A top-down pose model. ``input_size`` is (w, h); ``mean``/``std`` are RGB."""

    name: str
    version: str
    layout: str
    input_size: tuple[int, int]
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    output: PoseOutput
    simcc_split_ratio: float | None
    flip_pairs: tuple[tuple[int, int], ...]
    sha256: str
    license: str = "unknown"
    source: str = ""
    attribution: str = ""
    #: The converter (and its version) that made model.onnx, for converted models.
    converter: str = ""
    #: The person detector this model runs with (its card's name), where it has its own.
    detector: str = ""
    #: What the user should know about the keypoints (e.g. which are derived, not detected).
    notes: str = ""

    def directory(self) -> Path:
        return assets_root() / POSE_KIND / self.name / self.version

    def model_path(self) -> Path:
        return self.directory() / MODEL_FILE


@dataclass(frozen=True)
class DetectorCard:
    """A person detector: boxes (x1, y1, x2, y2 in input pixels) and scores out.

    ``output`` is ``dets`` (one ``(N, M, 5)`` tensor, an optional ``(N, M)`` label tensor
    after it; only label 0, person, is kept) or ``boxes-scores`` (``(N, M, 4)`` and
    ``(N, M)``). Frames are letterboxed into ``input_size`` (w, h).
    """

    name: str
    version: str
    input_size: tuple[int, int]
    score_threshold: float
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    rgb: bool
    nms_iou: float
    output: DetectorOutput
    sha256: str
    license: str = "unknown"
    source: str = ""
    attribution: str = ""
    converter: str = ""

    def directory(self) -> Path:
        return assets_root() / DETECTOR_KIND / self.name / self.version

    def model_path(self) -> Path:
        return self.directory() / MODEL_FILE


Card = TypeVar("Card", PoseModelCard, DetectorCard)


def _triple(
    values: tuple[float, ...], what: str, positive: bool = False
) -> tuple[float, float, float]:
    vals = tuple(float(v) for v in values)
    if len(vals) != 3 or (positive and min(vals) <= 0):
        raise PoseModelError(f"{what} must be 3 numbers{' > 0' if positive else ''}, got {values}")
    return vals[0], vals[1], vals[2]


def _checked_name(name: str, version: str) -> None:
    for what, value in (("name", name), ("version", version)):
        if not _NAME.match(value):
            raise PoseModelError(
                f"model {what} {value!r} must be letters, digits, '.', '_' or '-' "
                "(it becomes a folder name)"
            )


def install_card(onnx_path: Path, card: Card, force: bool) -> Card:
    """Copy the model in under a temporary name, rename it into place, then write card.json."""
    directory = card.directory()
    if (directory / CARD_FILE).exists() and not force:
        raise PoseModelError(
            f"{card.name} {card.version} is already registered at {directory}; "
            "pass --force to replace it or choose another --version"
        )
    directory.mkdir(parents=True, exist_ok=True)
    tmp_model = directory / f".{MODEL_FILE}.{os.getpid()}.tmp"
    tmp_card = directory / f".{CARD_FILE}.{os.getpid()}.tmp"
    try:
        shutil.copyfile(onnx_path, tmp_model)
        card = replace(card, sha256=sha256_of(tmp_model))
        tmp_card.write_text(json.dumps(asdict(card), indent=2) + "\n")
        os.replace(tmp_model, directory / MODEL_FILE)
        os.replace(tmp_card, directory / CARD_FILE)
    finally:
        tmp_model.unlink(missing_ok=True)
        tmp_card.unlink(missing_ok=True)
    return card


def add_pose_model(
    onnx_path: Path,
    layout: str,
    name: str,
    version: str = "1",
    input_size: tuple[int, int] | None = None,
    mean: tuple[float, float, float] = IMAGENET_MEAN,
    std: tuple[float, float, float] = IMAGENET_STD,
    output: PoseOutput | None = None,
    simcc_split_ratio: float | None = None,
    license: str = "unknown",
    source: str = "",
    force: bool = False,
) -> PoseModelCard:
    """Register a top-down pose ONNX model; the input size and output type default to the model's.

    Raises :class:`PoseModelError` when the ONNX inputs/outputs disagree with ``layout``,
    ``input_size`` or ``output`` (e.g. SimCC outputs declared as heatmaps).
    """
    from pipeline.pose.onnx_sessions import inspect_session  # onnxruntime: only to register
    from pipeline.pose.signatures import check_pose_signature

    _checked_name(name, version)
    lay = get_layout(layout)
    onnx_path = Path(onnx_path)
    session = inspect_session(onnx_path)
    size, kind, ratio = check_pose_signature(session, lay, input_size, output, simcc_split_ratio)
    card = PoseModelCard(
        name=name,
        version=version,
        layout=lay.name,
        input_size=size,
        mean=_triple(mean, "mean"),
        std=_triple(std, "std", positive=True),
        output=kind,
        simcc_split_ratio=ratio,
        flip_pairs=lay.flip_pairs,
        sha256="",
        license=license,
        source=source or str(onnx_path.resolve()),
    )
    return install_card(onnx_path, card, force)


def add_detector_model(
    onnx_path: Path,
    name: str,
    version: str = "1",
    input_size: tuple[int, int] | None = None,
    score_threshold: float = 0.5,
    mean: tuple[float, float, float] = (0.0, 0.0, 0.0),
    std: tuple[float, float, float] = (1.0, 1.0, 1.0),
    rgb: bool = False,
    nms_iou: float = 0.45,
    license: str = "unknown",
    source: str = "",
    force: bool = False,
) -> DetectorCard:
    """Register a person-detector ONNX model (boxes and scores out, see :class:`DetectorCard`)."""
    from pipeline.pose.onnx_sessions import inspect_session  # onnxruntime: only to register
    from pipeline.pose.signatures import check_detector_signature

    _checked_name(name, version)
    if not 0.0 <= score_threshold < 1.0:
        raise PoseModelError(f"score threshold {score_threshold} must be in [0, 1)")
    onnx_path = Path(onnx_path)
    size, kind = check_detector_signature(inspect_session(onnx_path), input_size)
    card = DetectorCard(
        name=name,
        version=version,
        input_size=size,
        score_threshold=float(score_threshold),
        mean=_triple(mean, "mean"),
        std=_triple(std, "std", positive=True),
        rgb=rgb,
        nms_iou=float(nms_iou),
        output=kind,
        sha256="",
        license=license,
        source=source or str(onnx_path.resolve()),
    )
    return install_card(onnx_path, card, force)


def _tuples(value: Any) -> Any:
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def _read_card(path: Path, cls: type[Card]) -> Card:
    try:
        raw = json.loads(path.read_text())
        return cls(**{k: _tuples(v) for k, v in raw.items()})
    except (OSError, json.JSONDecodeError, TypeError) as exc:
        raise PoseModelError(f"{path} is not a valid model card ({exc}); register again") from exc


def _version_key(version: str) -> tuple[tuple[int, int | str], ...]:
    return tuple((0, int(p)) if p.isdigit() else (1, p) for p in re.split(r"[.\-_]", version))


def _list(kind: str, cls: type[Card]) -> list[Card]:
    root = assets_root() / kind
    cards = [_read_card(p, cls) for p in sorted(root.glob(f"*/*/{CARD_FILE}"))]
    return sorted(cards, key=lambda c: (c.name, _version_key(c.version)))


def list_pose_models() -> list[PoseModelCard]:
    """Every registered pose model, by name then version."""
    return _list(POSE_KIND, PoseModelCard)


def list_detector_models() -> list[DetectorCard]:
    """Every registered person detector, by name then version."""
    return _list(DETECTOR_KIND, DetectorCard)


def _get(kind: str, cards: list[Card], name: str | None, version: str | None, hint: str) -> Card:
    if not cards:
        raise PoseModelError(f"no {kind} model is registered under {assets_root() / kind}; {hint}")
    names = sorted({c.name for c in cards})
    if name is None:
        if len(names) > 1:
            raise PoseModelError(f"several {kind} models are registered; name one of {names}")
        name = names[0]
    matching = [c for c in cards if c.name == name and (version is None or c.version == version)]
    if not matching:
        what = f"{name!r}" + (f" version {version!r}" if version else "")
        raise PoseModelError(f"no {kind} model {what} is registered (have: {names}); {hint}")
    card = matching[-1]
    if not card.model_path().is_file():
        raise PoseModelError(f"{card.model_path()} is missing; {hint} (with --force)")
    return card


def get_pose_model(name: str | None = None, version: str | None = None) -> PoseModelCard:
    """The card of a registered pose model (latest version unless one is named).

    ``name=None`` is ``auto``: the only registered model; with several, the manifest's
    ``default_pose`` if it is one of them (so fetching blazepose-heavy beside it changes no
    default run), else an error asking for a name.
    """
    cards = list_pose_models()
    names = {c.name for c in cards}
    default = load_registry().default_pose
    if name is None and len(names) > 1 and default in names:
        name = default
    return _get(POSE_KIND, cards, name, version, ADD_POSE_HINT)


def get_detector_model(name: str | None = None, version: str | None = None) -> DetectorCard:
    """The card of a registered person detector (latest version unless one is named)."""
    return _get(DETECTOR_KIND, list_detector_models(), name, version, ADD_DETECTOR_HINT)
