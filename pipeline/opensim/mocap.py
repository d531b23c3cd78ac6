"""Marker-based motion capture (C3D) -> OpenSim coordinates on the Pose2Sim "simple" model.

For real movement to train the enhancer on, as the paper does with its 16 datasets: read the
C3D (ezc3d), convert mm -> m and Z-up -> Y-up, strip ``Subject:`` label prefixes, treat zeros
and NaN as gaps; resample; pick a still, upright window; scale the generic model to the
subject with a marker set placed on it (``models/markersets/<name>.xml``; the ScaleTool's
marker placer moves each marker onto that window); then IK over the whole trial.

Axes: C3D (x, y, z) with z up becomes OpenSim (X, Y, Z) = (y, z, x), a proper rotation.
"""

from __future__ import annotations

import logging
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import opensim as osim

from models.registry import load_registry
from pipeline.errors import InverseKinematicsError, MocapError, StaticTrialError
from pipeline.io.mot import read_mot, write_mot
from pipeline.io.trc import write_trc
from pipeline.model_assets import registry_errors
from pipeline.opensim.ik import (
    configure_ik_tool,
    full_coordinates,
    marker_errors,
    marker_locations_file,
    run_ik_tool,
)
from pipeline.opensim.model import (
    GENERIC_HEIGHT_M,
    MODEL_FILE,
    MODEL_NAME,
    load_model,
    set_default_pose,
    trim_for_ik,
)
from pipeline.opensim.setup import (
    MarkerSetFiles,
    marker_names,
    opensim_log,
    run_scale_tool,
    visible_markers,
)
from pipeline.trajectories import Coordinates, MarkerTrajectories

log = logging.getLogger(__name__)

MARKERSET_DIR: Final[Path] = Path(__file__).resolve().parents[2] / "models" / "markersets"
_SIDES: Final[tuple[tuple[str, str], ...]] = (("R", "r"), ("L", "l"))
#: Scaling of the CMU set: (measurement, marker pairs, bodies); ``{S}``/``{s}`` = side.
CMU_MEASUREMENTS: Final[tuple[tuple[str, tuple[tuple[str, str], ...], tuple[str, ...]], ...]] = (
    (
        "pelvis",
        (("RFWT", "LFWT"), ("RBWT", "LBWT"), ("RFWT", "RBWT"), ("LFWT", "LBWT")),
        ("pelvis", "sacrum"),
    ),
    (
        "torso",
        (("C7", "RFWT"), ("C7", "LFWT"), ("CLAV", "RBWT"), ("CLAV", "LBWT"), ("RSHO", "LSHO")),
        ("torso",),
    ),
    ("head", (("RFHD", "RBHD"), ("LFHD", "LBHD"), ("RFHD", "LFHD")), ("head",)),
    ("femur_{s}", (("{S}FWT", "{S}KNE"), ("{S}BWT", "{S}KNE")), ("femur_{s}", "patella_{s}")),
    ("tibia_{s}", (("{S}KNE", "{S}ANK"),), ("tibia_{s}",)),
    (
        "foot_{s}",
        (("{S}HEE", "{S}TOE"), ("{S}HEE", "{S}MT5")),
        ("talus_{s}", "calcn_{s}", "toes_{s}"),
    ),
    ("humerus_{s}", (("{S}SHO", "{S}ELB"),), ("humerus_{s}",)),
    ("forearm_{s}", (("{S}ELB", "{S}WRA"), ("{S}ELB", "{S}WRB")), ("ulna_{s}", "radius_{s}")),
    ("hand_{s}", (("{S}WRA", "{S}FIN"), ("{S}WRB", "{S}FIN")), ("hand_{s}",)),
)
#: Markers on soft tissue or wands count less in IK than those on bony landmarks.
CMU_LOW_WEIGHT: Final[tuple[str, ...]] = (
    "RTHI",
    "LTHI",
    "RSHN",
    "LSHN",
    "RUPA",
    "LUPA",
    "RFRM",
    "LFRM",
    "RBAK",
)


#: Other spellings of the CMU labels seen in the wild (the database's files say RBAC).
LABEL_ALIASES: Final[dict[str, str]] = {"RBAC": "RBAK"}


_AXIAL_ARM: Final[tuple[str, ...]] = ("arm_rot", "pro_sup", "wrist_")


@dataclass(frozen=True)
class MocapConfig:
    markerset: str = "cmu"
    #: Resample to this rate before IK (None keeps the file's rate).
    rate_hz: float | None = 60.0
    #: Length of the still window the model is scaled on.
    static_window_s: float = 0.5
    mass_kg: float = 70.0
    low_weight: float = 0.3
    ik_accuracy: float = 1e-5
    opensim_log_level: str = "info"


@dataclass(frozen=True)
class MocapResult:
    """coordinates: every coordinate of the model (deg / m) over the solved frames.
    marker_rms_m: ``(T,)`` RMS IK marker error. static_s: the window scaled on."""

    coordinates: Coordinates
    markers: MarkerTrajectories
    model_path: Path
    mot_path: Path | None
    marker_rms_m: np.ndarray
    static_s: tuple[float, float]
    seconds: float


def markerset_path(name: str) -> Path:
    path = MARKERSET_DIR / f"{name}.xml"
    if not path.is_file():
        known = sorted(p.stem for p in MARKERSET_DIR.glob("*.xml"))
        raise MocapError(f"unknown mocap marker set {name!r}; known: {', '.join(known)}")
    return path


def read_c3d(path: Path | str) -> MarkerTrajectories:
    """C3D points -> ``(T, M, 3)`` metres, Y up; zeros/NaN/residual < 0 become NaN."""
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise MocapError(f"no such C3D file: {path}")
    try:
        c3d = ezc3d.c3d(str(path))
    except (RuntimeError, ValueError) as exc:
        raise MocapError(f"cannot read {path.name} as C3D: {exc}") from exc
    params = c3d["parameters"]["POINT"]
    labels = [str(lab).split(":")[-1].strip() for lab in params["LABELS"]["value"]]
    labels = [LABEL_ALIASES.get(lab, lab) for lab in labels]
    rate = float(np.asarray(params["RATE"]["value"]).ravel()[0])
    unit = str(params.get("UNITS", {}).get("value", ["mm"])[0]).strip().lower()
    factor = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}.get(unit)
    if factor is None:
        raise MocapError(f"{path.name}: unknown point units {unit!r} (expected mm, cm or m)")
    points = np.asarray(c3d["data"]["points"], dtype=float)  # (4, M, T)
    if points.shape[1] != len(labels):
        raise MocapError(f"{path.name}: {points.shape[1]} points but {len(labels)} labels")
    dupes = sorted({n for n in labels if labels.count(n) > 1})
    keep = [i for i, n in enumerate(labels) if n and labels.index(n) == i]
    if dupes:
        log.warning("%s: duplicate labels %s; keeping the first of each", path.name, dupes)
    xyz = np.moveaxis(points[:3, keep], (0, 1, 2), (2, 1, 0))  # (T, M, 3)
    gap = ~np.isfinite(xyz).all(axis=2) | (np.abs(xyz).sum(axis=2) == 0)
    if points.shape[0] > 3:
        gap |= np.moveaxis(points[3, keep], 0, 1) < 0  # a negative residual marks a gap
    xyz = xyz[..., [1, 2, 0]] * factor
    xyz[gap] = np.nan
    return MarkerTrajectories.from_array([labels[i] for i in keep], xyz, rate)


def resample(traj: MarkerTrajectories, rate_hz: float) -> MarkerTrajectories:
    """Linear resampling; a new sample next to a gap is NaN."""
    if np.isclose(rate_hz, traj.rate_hz):
        return traj
    duration = (traj.n_frames - 1) / traj.rate_hz
    t = np.arange(int(np.floor(duration * rate_hz + 1e-9)) + 1) / rate_hz
    pos = t * traj.rate_hz
    i = np.minimum(np.floor(pos).astype(int), traj.n_frames - 2)
    f = (pos - i)[:, None, None]
    p = traj.positions
    out = (1 - f) * p[i] + f * p[i + 1]
    return MarkerTrajectories(traj.names, out, float(rate_hz), traj.times[0] + t)


def still_window(traj: MarkerTrajectories, window_s: float) -> tuple[int, int]:
    """Frames ``[a, b)`` where the body is upright, every marker seen, and the markers move
    least relative to the pelvis (bounding-box diagonal, worst marker)."""
    n = max(int(round(window_s * traj.rate_hz)), 1)
    pelvis = [m for m in ("RFWT", "LFWT", "RBWT", "LBWT") if m in traj.names]
    heads = [m for m in ("RFHD", "LFHD", "RBHD", "LBHD", "C7") if m in traj.names]
    if not pelvis or not heads or traj.n_frames < n:
        raise StaticTrialError("the trial lacks waist or head markers, or is too short to scale")
    p = traj.positions
    root = np.nanmean(traj.select(pelvis).positions, axis=1, keepdims=True)
    up = np.nanmean(traj.select(heads).positions, axis=1)[:, 1] - root[:, 0, 1]
    seen = np.isfinite(p).all(axis=(1, 2)) & (up > 0.3)
    rel = p - root
    best, best_cost = None, np.inf
    for a in range(0, traj.n_frames - n + 1, max(n // 4, 1)):
        if not seen[a : a + n].all():
            continue
        span = np.ptp(rel[a : a + n], axis=0)  # (M, 3)
        cost = float(np.linalg.norm(span, axis=1).max())
        if cost < best_cost:
            best, best_cost = a, cost
    if best is None:
        raise StaticTrialError(
            f"no {window_s:g} s window with every marker visible and the subject upright; "
            "the model cannot be scaled from this trial"
        )
    log.info("mocap: scaling on frames %d-%d (max motion %.0f mm)", best, best + n, 1e3 * best_cost)
    return best, best + n


def _scaling_setup(path: Path, markers: list[str], weights: dict[str, float]) -> Path:
    """Write a ScaleTool setup for the CMU set (measurements, marker placer tasks)."""
    root = ET.Element("OpenSimDocument", Version="40500")
    tool = ET.SubElement(root, "ScaleTool", name="mocap_scaled")
    for tag, text in (("mass", "70"), ("height", "-1"), ("age", "-1"), ("notes", "markerflow")):
        ET.SubElement(tool, tag).text = text
    maker = ET.SubElement(tool, "GenericModelMaker")
    ET.SubElement(maker, "model_file").text = "Unassigned"
    ET.SubElement(maker, "marker_set_file").text = "Unassigned"
    scaler = ET.SubElement(tool, "ModelScaler")
    ET.SubElement(scaler, "apply").text = "true"
    ET.SubElement(scaler, "scaling_order").text = " measurements"
    objects = ET.SubElement(ET.SubElement(scaler, "MeasurementSet"), "objects")
    for name, pairs, bodies in CMU_MEASUREMENTS:
        sides = _SIDES if "{s}" in name else (("", ""),)
        for big, small in sides:
            m = ET.SubElement(objects, "Measurement", name=name.format(s=small))
            ET.SubElement(m, "apply").text = "true"
            pair_objs = ET.SubElement(ET.SubElement(m, "MarkerPairSet"), "objects")
            for a, b in pairs:
                pair = ET.SubElement(pair_objs, "MarkerPair")
                ET.SubElement(pair, "markers").text = f" {a.format(S=big)} {b.format(S=big)}"
            body_objs = ET.SubElement(ET.SubElement(m, "BodyScaleSet"), "objects")
            for body in bodies:
                bs = ET.SubElement(body_objs, "BodyScale", name=body.format(s=small))
                ET.SubElement(bs, "axes").text = " X Y Z"
    ET.SubElement(scaler, "preserve_mass_distribution").text = "true"
    placer = ET.SubElement(tool, "MarkerPlacer")
    ET.SubElement(placer, "apply").text = "true"
    tasks = ET.SubElement(ET.SubElement(placer, "IKTaskSet"), "objects")
    for name in markers:
        task = ET.SubElement(tasks, "IKMarkerTask", name=name)
        ET.SubElement(task, "apply").text = "true"
        ET.SubElement(task, "weight").text = f"{weights.get(name, 1.0):g}"
    ET.SubElement(placer, "max_marker_movement").text = "-1"
    ET.indent(root)
    ET.ElementTree(root).write(path, encoding="UTF-8", xml_declaration=True)
    return path


def _weights(config: MocapConfig) -> dict[str, float]:
    return {m: config.low_weight for m in CMU_LOW_WEIGHT}


@registry_errors()
def scale(
    traj: MarkerTrajectories, window: tuple[int, int], out_dir: Path, config: MocapConfig
) -> Path:
    """Scale the generic model on frames ``window`` and place the markers; the model path.

    Two passes, as pipeline.opensim.scaling.scale_model does: the ModelScaler measures marker
    pairs on the model in its default pose (arms out in a T), so pairs across a joint (SHO-ELB)
    over-scale an arms-down subject; the second pass scales a generic model posed like the
    subject (IK of the window's mean pose on the first result).
    """
    entry = load_registry().get(MODEL_NAME)
    markers_xml = markerset_path(config.markerset)
    names = sorted(marker_names(osim.MarkerSet(str(markers_xml))))
    setup = _scaling_setup(out_dir / "mocap_scale_setup_template.xml", names, _weights(config))
    generic = entry.file(MODEL_FILE)
    files = MarkerSetFiles(config.markerset, generic, markers_xml, setup, setup)
    trc = write_trc(out_dir / "mocap_static.trc", traj)
    span = (float(traj.times[window[0]]), float(traj.times[window[1] - 1]))
    still = traj.frames(*window)
    available = visible_markers(still) & set(names)
    model = out_dir / f"scaled_{config.markerset}.osim"
    outputs = (
        model,
        out_dir / f"scale_factors_{config.markerset}.xml",
        out_dir / "scale_setup.xml",
    )
    subject = (GENERIC_HEIGHT_M, config.mass_kg)  # height is informational for the ScaleTool
    log_path = out_dir / "mocap_scale.log"
    with opensim_log(log_path, config.opensim_log_level):
        run_scale_tool(files, generic, trc, span, subject, available, outputs)
    mean = np.nanmean(still.positions, axis=0, keepdims=True)
    pose, _ = inverse_kinematics(
        model,
        MarkerTrajectories(still.names, mean, still.rate_hz, still.times[:1]),
        out_dir,
        config,
        name="mocap_static_pose",
    )
    # Axial rotations of a nearly straight arm (arm_rot vs pro_sup) are barely observable and
    # do not change the marker-pair distances: keep them at the generic defaults, or the
    # second pass starts (and stays) in the first pass's compensating pose.
    keep = [i for i, n in enumerate(pose.names) if not n.startswith(_AXIAL_ARM)]
    pose = Coordinates(tuple(pose.names[i] for i in keep), pose.values[:, keep], pose.times)
    posed = out_dir / "generic_posed.osim"
    with opensim_log(log_path, config.opensim_log_level, append=True):
        set_default_pose(load_model(generic), pose).printToXML(str(posed))
        run_scale_tool(files, posed, trc, span, subject, available, outputs)
        original = load_model(generic)
        set_default_pose(load_model(model), original).printToXML(str(model))
    return model


def inverse_kinematics(
    model_path: Path,
    traj: MarkerTrajectories,
    out_dir: Path,
    config: MocapConfig,
    name: str = "mocap_ik",
) -> tuple[Coordinates, np.ndarray]:
    """IK of every frame; returns all model coordinates (pruned ones at defaults) and the
    per-frame RMS marker error (m)."""
    trc = write_trc(out_dir / f"{name}.trc", traj)
    raw_mot = out_dir / f"{name}.tmp.mot"
    log_path = out_dir / f"{name}.log"
    weights = _weights(config)
    with opensim_log(log_path, config.opensim_log_level):
        model = load_model(model_path)
        names = tuple(c.getName() for c in model.getCoordinateSet())
        present = {
            n
            for n, ok in zip(traj.names, np.isfinite(traj.positions).any(axis=(0, 2)), strict=True)
            if ok
        }
        used = sorted(marker_names(model.getMarkerSet()) & present)
        if len(used) < 6:
            raise InverseKinematicsError(f"only {len(used)} marker(s) of the set have data")
        trim = trim_for_ik(model, used)
        tool = osim.InverseKinematicsTool()
        tasks = tool.getIKTaskSet()
        for marker in used:
            task = osim.IKMarkerTask()
            task.setName(marker)
            task.setWeight(weights.get(marker, 1.0))
            task.setApply(True)
            tasks.cloneAndAppend(task)
        configure_ik_tool(tool, name, model, trc, traj.times, raw_mot, config.ik_accuracy)
        run_ik_tool(tool, name, raw_mot, log_path)
    coords = full_coordinates(read_mot(raw_mot), names, trim)
    raw_mot.unlink()
    locations = marker_locations_file(raw_mot, name)
    rms, _, _ = marker_errors(locations, traj.select(used))
    locations.unlink()
    return coords, rms


def c3d_to_coordinates(
    path: Path | str,
    out_dir: Path | str,
    config: MocapConfig | None = None,
    mot_path: Path | str | None = None,
) -> MocapResult:
    """The whole conversion; writes the scaled model and OpenSim files into ``out_dir`` and,
    with ``mot_path``, the coordinates as a .mot (degrees)."""
    cfg = config or MocapConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    traj = read_c3d(path)
    return markers_to_coordinates(traj, out, cfg, mot_path, start)


def markers_to_coordinates(
    traj: MarkerTrajectories,
    out_dir: Path,
    config: MocapConfig,
    mot_path: Path | str | None = None,
    start: float | None = None,
) -> MocapResult:
    """Markers (metres, Y up, marker-set names) -> coordinates; see c3d_to_coordinates."""
    start = time.perf_counter() if start is None else start
    known = marker_names(osim.MarkerSet(str(markerset_path(config.markerset))))
    ours = [n for n in traj.names if n in known]
    if len(ours) < 10:
        raise MocapError(
            f"only {len(ours)} of the {config.markerset!r} markers are in the file "
            f"(it has {', '.join(traj.names[:12])}...); wrong marker set?"
        )
    traj = traj.select(ours)
    if config.rate_hz:
        traj = resample(traj, config.rate_hz)
    window = still_window(traj, config.static_window_s)
    model = scale(traj, window, out_dir, config)
    coords, rms = inverse_kinematics(model, traj, out_dir, config)
    written = write_mot(mot_path, coords, name="mocap") if mot_path else None
    static_s = (float(traj.times[window[0]]), float(traj.times[window[1] - 1]))
    return MocapResult(coords, traj, model, written, rms, static_s, time.perf_counter() - start)
