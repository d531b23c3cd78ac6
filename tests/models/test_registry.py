from pathlib import Path

import pytest

from models.registry import RegistryError, load_registry, parse_manifest, sha256_of


def test_manifest_lists_required_models() -> None:
    reg = load_registry()
    enhancer = reg.get("opencap-v0.3", kind="enhancer")
    assert {f.path for f in enhancer.files} == {
        f"{p}/{n}" for p in ("body", "arm") for n in ("model.onnx", "mean.npy", "std.npy")
    }
    model = reg.get("pose2sim-simple", kind="opensim-model")
    assert "Model_Pose2Sim_simple.osim" in {f.path for f in model.files}
    for m in reg.models:
        assert m.license and m.source
        for f in m.files:
            assert len(f.sha256) == 64


def test_installed_assets_verify() -> None:
    # An on-request model (blazepose-heavy) is checked once it was fetched.
    for m in load_registry().models:
        if m.requested():
            assert m.verify() == [], f"{m.name}: run `markerflow models fetch`"


def test_blazepose_heavy_is_on_request_from_the_npm_tarball() -> None:
    reg = load_registry()
    heavy = reg.get("blazepose-heavy", kind="pose")
    source = reg.sources[heavy.source]
    assert heavy.on_request and not reg.get("blazepose-full").on_request
    assert (heavy.convert, heavy.detector) == ("blazepose-landmark", "blazepose-detector")
    assert source.kind == "npm-tarball" and source.requirement == "@mediapipe/pose@0.5.1675469404"
    assert source.url.endswith("/@mediapipe/pose/-/pose-0.5.1675469404.tgz")
    assert heavy.files[0].member == "package/pose_landmark_heavy.tflite"
    assert reg.default_pose == "blazepose-full"


NPM_SOURCE = """
schema = 1
[sources.npm]
kind = "npm-tarball"
package = "@scope/pkg@1.0"
tarball = "scope-pkg-1.0.tgz"
url = "https://registry.npmjs.org/@scope/pkg/-/pkg-1.0.tgz"
sha256 = "{sha}"
"""


def test_npm_source_needs_its_url_and_known_kinds() -> None:
    reg = parse_manifest(NPM_SOURCE.format(sha="0" * 64))
    assert reg.sources["npm"].archive == "scope-pkg-1.0.tgz"
    text = NPM_SOURCE.format(sha="0" * 64)
    with pytest.raises(RegistryError, match="source npm \\(npm-tarball\\) has no 'url'"):
        parse_manifest("\n".join(line for line in text.splitlines() if "url" not in line))
    with pytest.raises(RegistryError, match="'conda' is not one of"):
        parse_manifest(text.replace('kind = "npm-tarball"', 'kind = "conda"'))


def test_bad_fetch_mode_and_default_pose_rejected() -> None:
    model = """
[[models]]
name = "x"
version = "1"
kind = "pose"
source = "local"
license = "MIT"
fetch = "{fetch}"
files = []
"""
    with pytest.raises(RegistryError, match="fetch 'sometimes'"):
        parse_manifest("schema = 1\n" + model.format(fetch="sometimes"))
    with pytest.raises(RegistryError, match="default_pose 'y' is not a pose model"):
        parse_manifest('schema = 1\ndefault_pose = "y"\n' + model.format(fetch="on-request"))
    assert parse_manifest('schema = 1\ndefault_pose = "x"\n' + model.format(fetch="default"))


def test_unknown_model_names_the_known_ones() -> None:
    with pytest.raises(RegistryError, match="opencap-v0.3"):
        load_registry().get("nope", kind="enhancer")


def test_bad_kind_rejected() -> None:
    text = """
schema = 1
[[models]]
name = "x"
version = "1"
kind = "teapot"
source = "local"
license = "MIT"
files = []
"""
    with pytest.raises(RegistryError, match="teapot"):
        parse_manifest(text)


def test_missing_file_says_how_to_fix(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MARKERFLOW_MODELS_DIR", str(tmp_path))
    entry = load_registry().get("opencap-v0.3")
    with pytest.raises(RegistryError, match="markerflow models fetch"):
        entry.file("body/model.onnx")


def test_sha256(tmp_path: Path) -> None:
    p = tmp_path / "f"
    p.write_bytes(b"abc")
    assert sha256_of(p) == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
