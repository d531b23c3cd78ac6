"""Inverse kinematics on every core: a trial cut into chunks, solved in parallel processes and
stitched back into one result.

OpenSim solves IK frame by frame, each frame starting from the previous one's solution; the
first frame of a chunk starts instead from the model's default pose with the pelvis fitted to
that frame's markers (pipeline.opensim.ik_seed). At the default accuracy that lands where the
warm-started serial solve does: every frame of the real sample solved that way agrees with the
serial solve within 0.0024 deg on every DOF, and costs about one warm frame (16-19 ms of
solver CPU against 12-20 ms). So chunk ``i > 0`` starts only ``overlap_frames`` (1) before the
first frame it keeps: that frame is compared with the previous chunk's solution of it
(``stitch_max_deg``) and dropped; 10 cost ~8% of a 2-chunk solve of the sample's 98 frames
(54 frames a chunk, not 50) and changed the result by < 0.003 deg. A
chunk is then shifted by whole turns per rotational coordinate to continue the previous one
(it lands in (-180, 180] deg; the serial solve may have turned on past 180). Chunks are sized
so that every process solves about the same number of frames. The calling process solves the
first chunk itself while ``workers - 1`` processes of a kept pool solve the rest.

How close the stitched result is to a serial solve depends on the solver converging: at the
default accuracy (1e-8, pipeline.stage_configs.IKConfig) every DOF agrees to ~0.001 deg (at 1e-7
the arms' flat directions still differed by up to 0.07 deg on a synthetic walk); at the setups'
1e-5 the solver stops early in the arms' flat directions, so a serial solve started one frame
later wanders by degrees there (11.6 deg on the demo), as a chunk does.

Files written to ``out_dir``, as :func:`pipeline.opensim.ik.run_ik` writes them:
``<name>.trc``, ``<name>.mot``, ``<name>_marker_errors.sto``, ``<name>_ik_setup.xml`` (chunk 0's)
and ``<name>_ik.log`` (every chunk's log, one after the other). Chunk work files live in
``<name>_chunks/`` while it runs and are removed after.
"""

from __future__ import annotations

import logging
import shutil
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from pipeline.io.mot import write_mot
from pipeline.io.trc import write_trc
from pipeline.markers import TRANSLATIONAL_DOFS
from pipeline.opensim.ik import IKResult, run_ik, write_marker_errors
from pipeline.parallel import check_workers, kept_pool
from pipeline.stage_configs import IKConfig
from pipeline.trajectories import Coordinates, MarkerTrajectories

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ChunkConfig:
    """``overlap_frames``: warm-up frames solved before each chunk after the first;
    ``min_chunk_frames``: below that many kept frames per chunk, fewer chunks are used."""

    overlap_frames: int = 1
    min_chunk_frames: int = 20


@dataclass(frozen=True)
class ChunkedIK:
    """``result`` as :func:`run_ik` gives it (``seconds``: wall time of the whole solve);
    ``spans``: per chunk ``(solve_start, keep_start, stop)`` input frame indices;
    ``stitch_max_deg``: largest difference, over the rotational coordinates, between two
    chunks on the last frame of each overlap (0 with one chunk)."""

    result: IKResult
    spans: tuple[tuple[int, int, int], ...]
    stitch_max_deg: float


def chunk_spans(
    n_frames: int, workers: int, config: ChunkConfig | None = None
) -> list[tuple[int, int, int]]:
    """``(solve_start, keep_start, stop)`` per chunk: chunk ``i`` solves
    ``[solve_start, stop)`` and keeps ``[keep_start, stop)``; kept ranges tile ``[0, n)``."""
    cfg = config or ChunkConfig()
    check_workers(workers)
    ov = cfg.overlap_frames
    n_chunks = workers
    while n_chunks > 1 and (n_frames + ov * (n_chunks - 1)) / n_chunks - ov < cfg.min_chunk_frames:
        n_chunks -= 1
    if n_chunks == 1:
        return [(0, 0, n_frames)]
    total = n_frames + ov * (n_chunks - 1)  # frames solved, warm-up included
    spans, keep = [], 0
    for i in range(n_chunks):
        solved = total // n_chunks + (1 if i < total % n_chunks else 0)
        stop = keep + solved - (ov if i else 0)
        spans.append((keep - ov if i else 0, keep, stop))
        keep = stop
    return spans


def run_ik_chunked(
    model_path: Path | str,
    trial: MarkerTrajectories,
    out_dir: Path | str,
    markerset: str = "lstm",
    name: str = "trial",
    config: IKConfig | None = None,
    workers: int = 1,
    chunks: ChunkConfig | None = None,
) -> ChunkedIK:
    """:func:`run_ik` of ``trial`` (positions ``(T, M, 3)``, m) over ``workers`` processes."""
    spans = chunk_spans(trial.n_frames, workers, chunks)
    if len(spans) == 1:
        return ChunkedIK(run_ik(model_path, trial, out_dir, markerset, name, config), (), 0.0)
    start = time.perf_counter()
    out = Path(out_dir)
    work = out / f"{name}_chunks"
    shutil.rmtree(work, ignore_errors=True)
    parts = [
        (
            model_path,
            trial.frames(a, stop),
            work / str(i),
            markerset,
            name,
            config,
        )
        for i, (a, _, stop) in enumerate(spans)
    ]
    # This process solves the first chunk itself while the pool solves the rest: one process
    # fewer, and the first chunk is solved as warm as a serial solve would be. The pool's
    # processes stay up for the next trial (pipeline.parallel.kept_pool).
    with kept_pool(len(spans) - 1) as pool:
        rest = [pool.submit(_solve, part) for part in parts[1:]]
        first = _solve(parts[0])
        results = _unwrap(trial, [first, *(f.result() for f in rest)])
    stitched = _stitch(trial, spans, results, out, name)
    res = IKResult(
        mot_path=stitched[0],
        marker_errors_path=stitched[1],
        coordinates=stitched[2],
        marker_rms_m=stitched[3],
        marker_max_m=stitched[4],
        seconds=time.perf_counter() - start,
        skipped_frames=stitched[5],
        dropped=tuple(sorted({d for r in results for d in r.dropped})),
        unobserved=results[0].unobserved,
        log_path=stitched[6],
    )
    shutil.rmtree(work, ignore_errors=True)
    return ChunkedIK(res, tuple(spans), _stitch_gap(trial, spans, results))


def _solve(args: tuple) -> IKResult:
    model_path, part, work, markerset, name, config = args
    return run_ik(model_path, part, work, markerset, name, config)


def _unwrap(trial: MarkerTrajectories, results: list[IKResult]) -> list[IKResult]:
    """Each chunk after the first shifted by whole turns per rotational coordinate to continue
    the previous one: a chunk solved from its own first frame lands in (-180, 180] deg, where
    the serial solve (unclamped) may have turned on past 180."""
    names = results[0].coordinates.names
    rot = np.array([n not in TRANSLATIONAL_DOFS for n in names])
    half = 0.5 / trial.rate_hz
    out = results[:1]
    for res in results[1:]:
        prev, cur = out[-1].coordinates, res.coordinates
        # this chunk's first frame, solved by the previous one too (else its neighbour)
        same = np.flatnonzero(np.abs(prev.times - cur.times[0]) < half)
        ref = prev.values[same[0] if same.size else -1]
        turns = np.where(rot, np.round((ref - cur.values[0]) / 360.0), 0.0)
        if turns.any():
            shifted = Coordinates(names, cur.values + 360.0 * turns, cur.times)
            res = replace(res, coordinates=shifted)
        out.append(res)
    return out


def _stitch(
    trial: MarkerTrajectories,
    spans: list[tuple[int, int, int]],
    results: list[IKResult],
    out: Path,
    name: str,
) -> tuple:
    values, times, rms, peak, count, skipped = [], [], [], [], [], []
    half = 0.5 / trial.rate_hz  # the .mot's times are rounded
    for (a, keep, _), res in zip(spans, results, strict=True):
        rows = np.flatnonzero(res.coordinates.times >= trial.times[keep] - half)
        values.append(res.coordinates.values[rows])
        times.append(res.coordinates.times[rows])
        rms.append(res.marker_rms_m[rows])
        peak.append(res.marker_max_m[rows])
        count.append(np.loadtxt(res.marker_errors_path, skiprows=7, ndmin=2)[rows, 3])
        skipped += [a + i for i in res.skipped_frames if a + i >= keep]
    names = results[0].coordinates.names
    coords = Coordinates(names, np.concatenate(values), np.concatenate(times))
    solved = np.setdiff1d(np.arange(trial.n_frames), skipped)
    kept = MarkerTrajectories(
        trial.names, trial.positions[solved], trial.rate_hz, trial.times[solved]
    )
    write_trc(out / f"{name}.trc", kept)
    mot = write_mot(out / f"{name}.mot", coords, name=name)
    rms_all, peak_all = np.concatenate(rms), np.concatenate(peak)
    errors = write_marker_errors(
        out / f"{name}_marker_errors.sto", coords.times, rms_all, peak_all, np.concatenate(count)
    )
    setup = f"{name}_ik_setup.xml"
    shutil.copyfile(results[0].log_path.with_name(setup), out / setup)
    log_path = out / f"{name}_ik.log"
    log_path.write_text(
        "".join(
            f"--- chunk {i}: frames {a}-{stop - 1} (kept from {keep})\n" + r.log_path.read_text()
            for i, ((a, keep, stop), r) in enumerate(zip(spans, results, strict=True))
        )
    )
    return mot, errors, coords, rms_all, peak_all, tuple(skipped), log_path


def _stitch_gap(
    trial: MarkerTrajectories, spans: list[tuple[int, int, int]], results: list[IKResult]
) -> float:
    """Max rotational difference between neighbouring chunks at the last overlapped frame."""
    names = results[0].coordinates.names
    rot = [i for i, n in enumerate(names) if n not in TRANSLATIONAL_DOFS]
    gap, half = 0.0, 0.5 / trial.rate_hz
    for i in range(1, len(spans)):
        t = float(trial.times[spans[i][1] - 1])  # last warm-up frame of chunk i
        prev, cur = results[i - 1].coordinates, results[i].coordinates
        a = np.flatnonzero(np.abs(prev.times - t) < half)
        b = np.flatnonzero(np.abs(cur.times - t) < half)
        if a.size and b.size:
            gap = max(gap, float(np.abs(prev.values[a[0], rot] - cur.values[b[0], rot]).max()))
    return gap
