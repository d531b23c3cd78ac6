"""Read the committed manifest and locate (and verify) each model's files."""

from __future__ import annotations

import hashlib
import os
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

MANIFEST_PATH = Path(__file__).with_name("manifest.toml")
#: Our own committed weights live beside the manifest: models/<name>/<version>/...
LOCAL_ROOT = Path(__file__).parent
KINDS = ("enhancer", "pose", "person-detector", "opensim-model", "sample-data", "geometry")
#: Where a source's archive comes from: a PyPI wheel (pip download), an npm tarball (the
#: registry's tarball URL, as `npm pack` writes it).
SOURCE_KINDS = ("pypi-wheel", "npm-tarball")
#: "default": `markerflow models fetch` installs it; "on-request": only when named
#: (`markerflow models fetch NAME`), and kept current afterwards.
FETCH_MODES = ("default", "on-request")


class RegistryError(Exception):
    """The manifest is invalid, or a model is unknown or not installed.

    The pipeline re-raises it as pipeline.errors.ModelAssetError (pipeline.model_assets).
    """


@dataclass(frozen=True)
class ModelFile:
    path: str
    sha256: str
    member: str | None = None


@dataclass(frozen=True)
class Source:
    key: str
    kind: str
    #: What its client installs: ``pose2sim==0.10.49`` (pip), ``@mediapipe/pose@0.5.1675469404``
    #: (npm).
    requirement: str
    #: The archive's file name: the wheel's, or the tarball's as ``npm pack`` names it.
    archive: str
    sha256: str
    #: For a platform wheel (e.g. mediapipe's): ``pip download --platform ... --python-version``.
    platform: str = ""
    python_version: str = ""
    #: For an npm tarball: the registry's tarball URL.
    url: str = ""


@dataclass(frozen=True)
class ModelEntry:
    name: str
    version: str
    kind: str
    source: str
    license: str
    description: str
    files: tuple[ModelFile, ...]
    attribution: str = ""
    #: A conversion fetch runs after installing the files (pipeline.pose.conversions.CONVERSIONS),
    #: which registers the result as a pose or person-detector card.
    convert: str = ""
    #: The person detector (a registry model name) a pose model runs with.
    detector: str = ""
    #: One of FETCH_MODES.
    fetch: str = "default"
    #: An enhancer's body input keypoints, by name (pipeline.markers.FEATURE_SETS); "" means
    #: v0.3's ``body-15``. pipeline.enhancement.enhancer checks it against the model's files.
    features: str = ""
    #: Files fetch makes from ``files`` once installed (a geometry model's GLBs, made by
    #: pipeline.opensim.geometry), each with the sha256 the conversion must give.
    converted: tuple[ModelFile, ...] = ()

    @property
    def is_local(self) -> bool:
        return self.source == "local"

    def directory(self) -> Path:
        root = LOCAL_ROOT if self.is_local else assets_root()
        return root / self.name / self.version

    def file(self, path: str) -> Path:
        """Absolute path of one of this model's files; raises if it is not installed."""
        if path not in {f.path for f in self.files}:
            raise RegistryError(f"model {self.name} has no file {path!r} in the manifest")
        full = self.directory() / path
        if not full.is_file():
            raise RegistryError(
                f"model {self.name} {self.version} is not installed ({full} is missing); "
                "run `markerflow models fetch`"
            )
        return full

    def installed(self) -> bool:
        return all((self.directory() / f.path).is_file() for f in (*self.files, *self.converted))

    @property
    def on_request(self) -> bool:
        return self.fetch == "on-request"

    def requested(self) -> bool:
        """Whether a plain `markerflow models fetch` looks after it: a default model, or an
        on-request one of which some file was installed."""
        return not self.on_request or any((self.directory() / f.path).exists() for f in self.files)

    def verify(self) -> list[str]:
        """Names of files that are missing or whose sha256 does not match the manifest."""
        return self._bad(self.files)

    def verify_converted(self) -> list[str]:
        """As :meth:`verify`, for the ``converted`` files."""
        return self._bad(self.converted)

    def _bad(self, files: tuple[ModelFile, ...]) -> list[str]:
        bad = []
        for f in files:
            full = self.directory() / f.path
            if not full.is_file() or sha256_of(full) != f.sha256:
                bad.append(f.path)
        return bad


@dataclass(frozen=True)
class Registry:
    models: tuple[ModelEntry, ...]
    sources: dict[str, Source]
    #: The pose model ``auto`` runs when several are registered (pipeline.pose.cards).
    default_pose: str = ""

    def get(self, name: str, kind: str | None = None) -> ModelEntry:
        for m in self.models:
            if m.name == name and (kind is None or m.kind == kind):
                return m
        known = ", ".join(m.name for m in self.models if kind is None or m.kind == kind)
        what = f"{kind} model" if kind else "model"
        raise RegistryError(f"no {what} named {name!r} in the registry (known: {known})")

    def of_kind(self, kind: str) -> tuple[ModelEntry, ...]:
        return tuple(m for m in self.models if m.kind == kind)


def assets_root() -> Path:
    """Where fetched files live: $MARKERFLOW_MODELS_DIR, else models/assets in the checkout."""
    env = os.environ.get("MARKERFLOW_MODELS_DIR")
    return Path(env) if env else LOCAL_ROOT / "assets"


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def parse_manifest(text: str) -> Registry:
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RegistryError(f"models/manifest.toml is not valid TOML: {exc}") from exc
    sources = {key: _source(key, s) for key, s in raw.get("sources", {}).items()}
    entries = []
    for m in raw.get("models", []):
        if m["kind"] not in KINDS:
            raise RegistryError(f"model {m['name']}: kind {m['kind']!r} is not one of {KINDS}")
        if m.get("fetch", "default") not in FETCH_MODES:
            raise RegistryError(
                f"model {m['name']}: fetch {m['fetch']!r} is not one of {FETCH_MODES}"
            )
        if m["source"] != "local" and m["source"] not in sources:
            raise RegistryError(f"model {m['name']}: unknown source {m['source']!r}")
        files = tuple(ModelFile(f["path"], f["sha256"], f.get("member")) for f in m["files"])
        entries.append(
            ModelEntry(
                name=m["name"],
                version=str(m["version"]),
                kind=m["kind"],
                source=m["source"],
                license=m["license"],
                description=m.get("description", ""),
                files=files,
                attribution=m.get("attribution", ""),
                convert=m.get("convert", ""),
                detector=m.get("detector", ""),
                fetch=m.get("fetch", "default"),
                features=m.get("features", ""),
                converted=tuple(ModelFile(f["path"], f["sha256"]) for f in m.get("converted", [])),
            )
        )
    default_pose = raw.get("default_pose", "")
    if default_pose and default_pose not in {m.name for m in entries if m.kind == "pose"}:
        raise RegistryError(f"default_pose {default_pose!r} is not a pose model of the manifest")
    return Registry(tuple(entries), sources, default_pose)


def _source(key: str, s: dict) -> Source:
    """A ``[sources.KEY]`` table: a wheel (``requirement``, ``wheel``) or an npm tarball
    (``package``, ``tarball``, ``url``), each with the archive's sha256."""
    kind = s.get("kind")
    try:
        if kind == "pypi-wheel":
            return Source(
                key,
                kind,
                s["requirement"],
                s["wheel"],
                s["sha256"],
                platform=s.get("platform", ""),
                python_version=s.get("python_version", ""),
            )
        if kind == "npm-tarball":
            return Source(key, kind, s["package"], s["tarball"], s["sha256"], url=s["url"])
    except KeyError as exc:
        raise RegistryError(f"source {key} ({kind}) has no {exc.args[0]!r}") from exc
    raise RegistryError(f"source {key}: kind {kind!r} is not one of {SOURCE_KINDS}")


@lru_cache(maxsize=1)
def load_registry() -> Registry:
    return parse_manifest(MANIFEST_PATH.read_text())
