"""Models that `markerflow models fetch` converts to ONNX and registers as cards.

MediaPipe ships BlazePose as TFLite; fetch installs the checked ``.tflite`` files under
``assets_root()/<name>/<version>/``, converts them (:mod:`pipeline.pose.tflite_onnx`) and registers
the ONNX as a pose or person-detector card (:mod:`pipeline.pose.cards`), recording the
license, the attribution, the source file's sha256 and the converter's version.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from models.registry import ModelEntry, assets_root
from pipeline.pose.blazepose_decoding import SMALL_TOE_RULE
from pipeline.pose.cards import (
    CARD_FILE,
    DETECTOR_KIND,
    POSE_KIND,
    DetectorCard,
    PoseModelCard,
    install_card,
    list_detector_models,
    list_pose_models,
)
from pipeline.pose.layouts import BLAZEPOSE_33
from pipeline.pose.onnx_sessions import inspect_session
from pipeline.pose.tflite_onnx import CONVERTER_VERSION, TfliteConversionError, convert_tflite

AnyCard = PoseModelCard | DetectorCard


def _source(model: ModelEntry) -> str:
    f = model.files[0]
    return f"{model.source}: {f.member} (sha256 {f.sha256})"


def _landmark_card(model: ModelEntry) -> PoseModelCard:
    return PoseModelCard(
        name=model.name,
        version=model.version,
        layout=BLAZEPOSE_33.name,
        input_size=(256, 256),
        mean=(0.0, 0.0, 0.0),
        std=(255.0, 255.0, 255.0),
        output="blazepose",
        simcc_split_ratio=None,
        flip_pairs=BLAZEPOSE_33.flip_pairs,
        sha256="",
        license=model.license,
        source=_source(model),
        attribution=model.attribution,
        converter=CONVERTER_VERSION,
        detector=model.detector,
        notes=f"RSmallToe and LSmallToe are {SMALL_TOE_RULE}",
    )


def _detector_card(model: ModelEntry) -> DetectorCard:
    return DetectorCard(
        name=model.name,
        version=model.version,
        input_size=(224, 224),
        score_threshold=0.5,
        mean=(127.5, 127.5, 127.5),
        std=(127.5, 127.5, 127.5),
        rgb=True,
        nms_iou=0.3,
        output="blazepose-ssd",
        sha256="",
        license=model.license,
        source=_source(model),
        attribution=model.attribution,
        converter=CONVERTER_VERSION,
    )


@dataclass(frozen=True)
class Conversion:
    """TFLite output tensors to keep (-> ONNX names), and the card the result is given."""

    outputs: dict[str, str]
    card: Callable[[ModelEntry], AnyCard]
    kind: str


CONVERSIONS: Final[dict[str, Conversion]] = {
    # Identity_2 (the 256x256 segmentation mask) is left out.
    "blazepose-landmark": Conversion(
        {
            "Identity": "landmarks",
            "Identity_1": "presence",
            "Identity_3": "heatmap",
            "Identity_4": "world_landmarks",
        },
        _landmark_card,
        POSE_KIND,
    ),
    "blazepose-detector": Conversion(
        {"Identity": "boxes", "Identity_1": "scores"}, _detector_card, DETECTOR_KIND
    ),
}


def _conversion(model: ModelEntry) -> Conversion:
    if model.convert not in CONVERSIONS:
        raise TfliteConversionError(
            f"model {model.name}: conversion {model.convert!r} is not one of {sorted(CONVERSIONS)}"
        )
    return CONVERSIONS[model.convert]


def installed_card(model: ModelEntry) -> AnyCard | None:
    """The model's registered card if it was made from these files by this converter."""
    conv = _conversion(model)
    cards: list[AnyCard] = list(
        list_pose_models() if conv.kind == POSE_KIND else list_detector_models()
    )
    for card in cards:
        if (card.name, card.version) == (model.name, model.version):
            fresh = card.converter == CONVERTER_VERSION and card.source == _source(model)
            return card if fresh and card.model_path().is_file() else None
    return None


def needs_conversion(model: ModelEntry) -> bool:
    return bool(model.convert) and installed_card(model) is None


def install_converted(model: ModelEntry) -> AnyCard:
    """Convert the model's (installed, checked) TFLite file and register the ONNX card."""
    conv = _conversion(model)
    tflite_path = model.file(model.files[0].path)
    onnx_model = convert_tflite(tflite_path.read_bytes(), conv.outputs)
    with tempfile.TemporaryDirectory(prefix="markerflow-convert-") as tmp:
        path = Path(tmp) / "model.onnx"
        path.write_bytes(onnx_model.SerializeToString())
        session = inspect_session(path)  # onnxruntime must load what was written
        names = sorted(o.name for o in session.get_outputs())
        if names != sorted(conv.outputs.values()):
            raise TfliteConversionError(f"converted {model.name} has outputs {names}")
        return install_card(path, conv.card(model), force=True)


def card_path(model: ModelEntry) -> Path:
    """Where the converted model's card.json goes."""
    return assets_root() / _conversion(model).kind / model.name / model.version / CARD_FILE
