"""`markerflow calibrate intrinsics|extrinsics|import`: checkerboard calibration to JSON.

Board sizes count inner corners, as OpenCV does; OpenCap's 11x8 board with 60 mm squares is
the default. World frame and board placements: ``pipeline.calibration.checkerboard``.
"""

from __future__ import annotations

import glob
import itertools
import math
import pickle
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Annotated, Any

import cv2
import numpy as np
import typer
from rich.console import Console

from pipeline.calibration.checkerboard import Placement, calibrate_extrinsics, calibrate_intrinsics
from pipeline.calibration.qualisys import load_qca
from pipeline.calibration.toml_import import SourceUp, cameras_from_opencap, read_toml
from pipeline.camera import Camera, load_cameras, save_cameras, unique_cameras
from pipeline.errors import CalibrationError
from pipeline.video import check_matches_calibration, probe_video, read_frames
from services.cli.errors import friendly
from services.cli.progress import step_progress

calibrate_app = typer.Typer(
    help="Camera calibration: intrinsics, extrinsics, or import from other tools.",
    no_args_is_help=True,
)
console = Console(soft_wrap=True)

#: RMS reprojection errors above this usually mean a bent board or the wrong resolution.
_HIGH_RMS_PX = 1.0

BoardOption = Annotated[
    str, typer.Option("--board", help="Inner corners COLSxROWS (OpenCap's board: 11x8).")
]
SquareOption = Annotated[float, typer.Option("--square-mm", help="Square side length, mm.")]
OutputOption = Annotated[Path, typer.Option("-o", "--output", help="Calibration JSON to write.")]


def parse_board(text: str) -> tuple[int, int]:
    """``"11x8"`` -> ``(11, 8)`` inner corners; typer.BadParameter otherwise."""
    parts = text.lower().replace(" ", "").split("x")
    if len(parts) != 2 or not all(p.isdigit() for p in parts):
        raise typer.BadParameter(
            f"{text!r} is not COLSxROWS inner corners, e.g. 11x8", param_hint="'--board'"
        )
    cols, rows = int(parts[0]), int(parts[1])
    if cols < 2 or rows < 2:
        raise typer.BadParameter(
            f"{text!r}: a board has at least 2x2 inner corners", param_hint="'--board'"
        )
    return cols, rows


def _check_square(square_mm: float) -> float:
    if not (math.isfinite(square_mm) and square_mm > 0):
        raise typer.BadParameter(f"must be positive, got {square_mm:g}", param_hint="'--square-mm'")
    return square_mm


def _named_paths(specs: Sequence[str], option: str) -> dict[str, Path]:
    """``["cam0=a.png", ...]`` -> ``{"cam0": Path("a.png"), ...}``."""
    out: dict[str, Path] = {}
    for spec in specs:
        name, sep, path = spec.partition("=")
        name = name.strip()
        if not sep or not name or not path:
            raise typer.BadParameter(f"{spec!r} is not CAMERA=PATH", param_hint=option)
        if name in out:
            raise typer.BadParameter(f"camera {name!r} is given twice", param_hint=option)
        out[name] = Path(path)
    return out


def _read_image(path: Path, camera: str) -> np.ndarray:
    if not path.is_file():
        raise CalibrationError(f"{camera}: image {path} does not exist")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise CalibrationError(f"{camera}: {path} is not an image OpenCV can read")
    return image


def _write(output: Path, cameras: Sequence[Camera]) -> None:
    output.parent.mkdir(parents=True, exist_ok=True)
    save_cameras(output, cameras)
    console.print(f"wrote {len(cameras)} camera(s) -> {output}", highlight=False)


def _print_positions(cameras: Sequence[Camera], rms_px: Sequence[float] | None = None) -> None:
    width = max(len(c.name) for c in cameras)
    for i, cam in enumerate(cameras):
        x, y, z = cam.centre_m
        rms = f"  rms {rms_px[i]:5.2f} px" if rms_px is not None else ""
        console.print(
            f"  {cam.name:<{width}}{rms}  position x {x:+.3f}  y {y:+.3f}  z {z:+.3f} m",
            highlight=False,
        )


@calibrate_app.command("intrinsics")
@friendly
def intrinsics(
    camera: Annotated[str, typer.Option("--camera", help="Camera name, as in the session.")],
    output: OutputOption,
    images: Annotated[
        str | None, typer.Option("--images", help="Glob of board images; quote it: 'c1/*.png'.")
    ] = None,
    video: Annotated[Path | None, typer.Option("--video", help="A video of the board.")] = None,
    every_n: Annotated[
        int, typer.Option("--every-n", min=1, help="Use every n-th video frame.")
    ] = 10,
    board: BoardOption = "11x8",
    square_mm: SquareOption = 60.0,
    min_boards: Annotated[
        int, typer.Option("--min-boards", min=3, help="Refuse with fewer board views.")
    ] = 10,
    rational_model: Annotated[
        bool, typer.Option("--rational-model", help="Fit 8 distortion coefficients, not 5.")
    ] = False,
) -> None:
    """Intrinsics of one camera from many views of a checkerboard (images or a video)."""
    size = parse_board(board)
    _check_square(square_mm)
    if (images is None) == (video is None):
        raise typer.BadParameter("give exactly one of --images GLOB or --video PATH")
    paths: list[Path] = []
    if images is not None:
        paths = sorted(Path(p) for p in glob.glob(images, recursive=True))
        if not paths:
            raise CalibrationError(f"{camera}: no images match {images!r}")
        frames: Iterator[np.ndarray] = (_read_image(p, camera) for p in paths)
        total: int | None = len(paths)
        source = f"{len(paths)} images"
    else:
        info = probe_video(video, camera)
        frames = itertools.islice(read_frames(video), 0, None, every_n)
        total = math.ceil(info.frame_count / every_n)
        turned = f", rotated {info.rotation_deg}°" if info.rotation_deg else ""
        source = f"{video.name} ({info.width}x{info.height}{turned}), every {every_n} frame(s)"

    with step_progress() as bar:
        task = bar.add_task(f"{camera}: finding the board", total=total)

        def counted() -> Iterator[np.ndarray]:
            for frame in frames:
                yield frame
                bar.advance(task)

        result = calibrate_intrinsics(
            counted(), camera, size, square_mm, min_boards, rational_model=rational_model
        )
    cam = result.camera
    console.print(
        f"{camera}: board {size[0]}x{size[1]} found in {len(result.frames_used)} of "
        f"{result.n_frames} frames from {source}",
        highlight=False,
    )
    if paths:
        missed = sorted(set(range(result.n_frames)) - set(result.frames_used))
        if missed:
            names = ", ".join(paths[i].name for i in missed[:5])
            more = f" (+{len(missed) - 5} more)" if len(missed) > 5 else ""
            console.print(f"  no board in: {names}{more}", highlight=False)
    console.print(
        f"  rms reprojection error {result.rms_px:.3f} px; image {cam.image_size[0]}x"
        f"{cam.image_size[1]}, fx {cam.K[0, 0]:.1f} fy {cam.K[1, 1]:.1f} "
        f"cx {cam.K[0, 2]:.1f} cy {cam.K[1, 2]:.1f} px",
        highlight=False,
    )
    if result.rms_px > _HIGH_RMS_PX:
        console.print(
            f"  [yellow]warning:[/] rms above {_HIGH_RMS_PX:g} px; is the board flat and "
            f"the square size {square_mm:g} mm?",
            highlight=False,
        )
    _write(output, [cam])


def _first_frame(path: Path, cam: Camera) -> np.ndarray:
    info = probe_video(path, cam.name)
    note = check_matches_calibration(info, cam.image_size, cam.name)
    if note:
        console.print(f"  [yellow]warning:[/] {note}", highlight=False)
    frame = next(read_frames(path), None)
    if frame is None:
        raise CalibrationError(f"{cam.name}: {path.name} has no decodable frame")
    return frame


@calibrate_app.command("extrinsics")
@friendly
def extrinsics(
    intrinsics_files: Annotated[
        list[Path],
        typer.Option("--intrinsics", help="Calibration JSON with intrinsics; repeat per file."),
    ],
    output: OutputOption,
    image: Annotated[
        list[str] | None,
        typer.Option("--image", help="CAMERA=PATH, one image of the board; repeat per camera."),
    ] = None,
    video: Annotated[
        list[str] | None,
        typer.Option("--video", help="CAMERA=PATH, a video whose first frame shows the board."),
    ] = None,
    placement: Annotated[
        Placement, typer.Option("--placement", help="Board on the floor or the back wall.")
    ] = "floor",
    board: BoardOption = "11x8",
    square_mm: SquareOption = 60.0,
) -> None:
    """Place every camera in one Y-up world from one view each of a board on the floor/wall."""
    size = parse_board(board)
    _check_square(square_mm)
    cameras = unique_cameras(
        [cam for path in intrinsics_files for cam in load_cameras(path)], "--intrinsics"
    )
    stills = _named_paths(image or [], "--image")
    clips = _named_paths(video or [], "--video")
    both = sorted(stills.keys() & clips.keys())
    if both:
        raise typer.BadParameter(f"camera(s) {both} have both --image and --video")
    names = [c.name for c in cameras]
    unknown = sorted((stills.keys() | clips.keys()) - set(names))
    if unknown:
        raise CalibrationError(
            f"--image/--video name camera(s) {unknown} that no --intrinsics file holds "
            f"(cameras: {names})"
        )
    missing = [n for n in names if n not in stills and n not in clips]
    if missing:
        raise CalibrationError(f"no --image or --video of the board for camera(s) {missing}")
    frames = [
        _read_image(stills[c.name], c.name) if c.name in stills else _first_frame(clips[c.name], c)
        for c in cameras
    ]
    result = calibrate_extrinsics(frames, cameras, placement, size, square_mm)
    console.print(
        f"board {size[0]}x{size[1]} ({square_mm:g} mm) on the {placement}; world Y up, metres, "
        "origin at the board's first inner corner",
        highlight=False,
    )
    _print_positions(result.cameras, result.rms_px)
    high = [c.name for c, r in zip(result.cameras, result.rms_px, strict=True) if r > _HIGH_RMS_PX]
    if high:
        console.print(
            f"  [yellow]warning:[/] rms above {_HIGH_RMS_PX:g} px for {high}; are the "
            "intrinsics for this resolution and the board flat?",
            highlight=False,
        )
    _write(output, result.cameras)


def _read_opencap(specs: Sequence[str]) -> dict[str, Any]:
    """``CAMERA=PATH`` or ``PATH`` (named after its folder, as OpenCap's Cam0/...) -> params."""
    params: dict[str, Any] = {}
    for spec in specs:
        name, sep, path_text = spec.partition("=")
        path = Path(path_text if sep else spec)
        name = name.strip() if sep else path.parent.name or path.stem
        if not name or name in params:
            raise typer.BadParameter(
                f"{spec!r}: camera name missing or repeated; use CAMERA=PATH",
                param_hint="--opencap",
            )
        try:
            with path.open("rb") as f:
                params[name] = pickle.load(f)
        except (pickle.UnpicklingError, EOFError, ImportError, AttributeError, ValueError) as exc:
            raise CalibrationError(f"{name}: {path} is not an OpenCap pickle ({exc})") from exc
    return params


@calibrate_app.command("import")
@friendly
def import_calibration(
    output: OutputOption,
    toml: Annotated[
        Path | None, typer.Option("--toml", help="anipose / Pose2Sim calibration TOML.")
    ] = None,
    source_up: Annotated[
        SourceUp,
        typer.Option(
            "--source-up",
            help="TOML world up axis (Pose2Sim: z); auto reads it from the cameras' image up.",
        ),
    ] = "auto",
    translation_to_m: Annotated[
        float | None,
        typer.Option(
            "--translation-to-m",
            help="TOML translation unit (mm: 0.001); default: told from the camera distances.",
        ),
    ] = None,
    qca: Annotated[
        Path | None,
        typer.Option("--qca", help="Qualisys .qca.txt (as Pose2Sim's demos ship it)."),
    ] = None,
    opencap: Annotated[
        list[str] | None,
        typer.Option(
            "--opencap",
            help="[CAMERA=]cameraIntrinsicsExtrinsics.pickle; repeat per camera. Pickles run "
            "code when read: only use your own OpenCap sessions'.",
        ),
    ] = None,
    placement: Annotated[
        Placement | None,
        typer.Option("--placement", help="OpenCap board: on the floor or the back wall."),
    ] = None,
) -> None:
    """Convert an anipose/Pose2Sim TOML, a Qualisys .qca.txt or OpenCap pickles to
    markerflow calibration JSON."""
    if sum((toml is not None, qca is not None, bool(opencap))) != 1:
        raise typer.BadParameter(
            "give exactly one of --toml PATH, --qca PATH or --opencap CAMERA=PATH ..."
        )
    if qca is not None:
        if placement is not None:
            raise typer.BadParameter("--placement applies to --opencap only")
        if not qca.is_file():
            raise CalibrationError(f"{qca} does not exist")
        cameras = load_qca(qca)
        what = f"{qca.name} (Qualisys, Z-up mm)"
    elif toml is not None:
        if placement is not None:
            raise typer.BadParameter("--placement applies to --opencap only")
        if not toml.is_file():
            raise CalibrationError(f"{toml} does not exist")
        imported = read_toml(toml, source_up, translation_to_m)
        cameras = list(imported.cameras)
        unit = {1.0: "m", 1e-3: "mm"}.get(imported.translation_to_m)
        unit = unit or f"x{imported.translation_to_m:g} m"
        what = f"{toml.name} ({imported.layout}, {imported.up.upper()} up, {unit})"
    else:
        if placement is None:
            raise typer.BadParameter(
                "OpenCap's board may lie on the floor or hang on the wall: give --placement"
            )
        cameras = cameras_from_opencap(_read_opencap(opencap or []), placement)
        what = f"OpenCap, board on the {placement}"
    console.print(f"imported {len(cameras)} camera(s) from {what}; world Y up:", highlight=False)
    _print_positions(cameras)
    _write(output, cameras)
