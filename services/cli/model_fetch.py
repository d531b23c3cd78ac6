"""Fetch registry files from their source archive, check every hash, rename into place."""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from models.registry import ModelEntry, Registry, RegistryError, Source, sha256_of
from pipeline.errors import ModelAssetError
from pipeline.opensim import geometry
from pipeline.pose.conversions import install_converted, needs_conversion
from services.cli.source_archives import (
    LOCAL_OPTION,
    check_archive,
    download_archive,
    open_members,
)

Progress = Callable[[str], None]


def install_from_archive(model: ModelEntry, source: Source, archive: Path) -> list[Path]:
    """Extract the model's members, verify each sha256, and rename each into place."""
    target = model.directory()
    written = []
    with open_members(source, archive) as members:
        for f in model.files:
            if f.member is None or f.member not in members.names:
                raise ModelAssetError(f"{archive.name} has no member {f.member!r} for {model.name}")
            dest = target / f.path
            dest.parent.mkdir(parents=True, exist_ok=True)
            tmp = dest.with_name(dest.name + ".part")
            with members.open(f.member) as src, tmp.open("wb") as out:
                while chunk := src.read(1 << 20):
                    out.write(chunk)
            digest = sha256_of(tmp)
            if digest != f.sha256:
                tmp.unlink()
                raise ModelAssetError(
                    f"{model.name}/{f.path}: sha256 {digest} does not match the registry "
                    f"({f.sha256})"
                )
            tmp.replace(dest)
            written.append(dest)
    return written


def _local_archive(source: Source, archives: Sequence[Path]) -> Path | None:
    """The ``--wheel`` / ``--tarball`` given for ``source`` (matched by file name), if any."""
    for a in archives:
        if a.name == source.archive:
            if not a.is_file():
                raise ModelAssetError(f"{LOCAL_OPTION[source.kind]} {a} does not exist")
            return a
    return None


def _pending(model: ModelEntry, force: bool) -> bool:
    if model.is_local:
        return False
    return (
        force or bool(model.verify()) or needs_conversion(model) or geometry.needs_conversion(model)
    )


def _wanted(registry: Registry, names: Sequence[str]) -> list[ModelEntry]:
    """The models named (with the detector each runs with), or else every requested one."""
    if not names:
        return [m for m in registry.models if m.requested()]
    try:
        named = [registry.get(n) for n in names]
    except RegistryError as exc:
        raise ModelAssetError(str(exc)) from None
    also = {m.detector for m in named if m.detector}
    return [m for m in registry.models if m in named or m.name in also]


def fetch_all(
    registry: Registry,
    archives: Path | Sequence[Path] | None = None,
    force: bool = False,
    progress: Progress = lambda _msg: None,
    names: Sequence[str] = (),
) -> list[ModelEntry]:
    """Install every requested non-local model that is missing, corrupt or not yet converted.

    ``names``: these models (and their detectors) only, on-request ones included; none: every
    default model, and every on-request one installed before. ``archives``: local copies of
    source archives (offline), each used for the source whose file name it has. Returns the
    models installed.
    """
    local = [archives] if isinstance(archives, Path) else list(archives or [])
    known = {s.archive for s in registry.sources.values()}
    unknown = [a for a in local if a.name not in known]
    if unknown:
        raise ModelAssetError(
            f"{unknown[0]} is not a source archive of the registry "
            f"(expected: {', '.join(sorted(known))})"
        )
    pending = [m for m in _wanted(registry, names) if _pending(m, force)]
    if not pending:
        return []
    by_source: dict[str, list[ModelEntry]] = {}
    for m in pending:
        by_source.setdefault(m.source, []).append(m)
    done: list[ModelEntry] = []
    for key, entries in by_source.items():
        source = registry.sources[key]
        with tempfile.TemporaryDirectory(prefix="markerflow-fetch-") as tmp:
            needs_files = [m for m in entries if force or m.verify()]
            if needs_files:
                path = _local_archive(source, local)
                if path is None:
                    progress(f"downloading {source.requirement}")
                    path = download_archive(source, Path(tmp), " ".join(names))
                check_archive(source, path)
                for m in needs_files:
                    progress(f"installing {m.name} {m.version}")
                    install_from_archive(m, source, path)
            for m in entries:
                if m.convert:
                    progress(f"converting {m.name} {m.version} to ONNX")
                    install_converted(m)
                if m.converted:
                    progress(f"converting {m.name} {m.version} meshes to GLB")
                    geometry.install_converted(m)
                done.append(m)
    return done
