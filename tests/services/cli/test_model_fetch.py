import hashlib
import io
import tarfile
import zipfile
from pathlib import Path

import pytest

import models.registry
from models.registry import load_registry, parse_manifest, sha256_of
from pipeline.errors import ModelAssetError
from pipeline.pose.cards import get_detector_model, get_pose_model
from pipeline.pose.tflite_onnx import CONVERTER_VERSION
from services.cli.model_fetch import fetch_all


def _wheel(tmp_path: Path, payload: bytes) -> Path:
    wheel = tmp_path / "demo-1.0-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as zf:
        zf.writestr("demo/weights.onnx", payload)
        zf.writestr("demo/other.txt", b"unused")
    return wheel


def _manifest(wheel_sha: str, file_sha: str, requirement: str = "demo==1.0") -> str:
    return f"""
schema = 1
[sources.demo]
kind = "pypi-wheel"
requirement = "{requirement}"
wheel = "demo-1.0-py3-none-any.whl"
sha256 = "{wheel_sha}"
[[models]]
name = "demo"
version = "1.0"
kind = "enhancer"
source = "demo"
license = "MIT"
files = [{{ path = "body/model.onnx", member = "demo/weights.onnx", sha256 = "{file_sha}" }}]
"""


@pytest.fixture
def models_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    out = tmp_path / "assets"
    monkeypatch.setenv("MARKERFLOW_MODELS_DIR", str(out))
    return out


def test_installs_and_verifies(tmp_path: Path, models_dir: Path) -> None:
    payload = b"onnx-bytes"
    wheel = _wheel(tmp_path, payload)
    reg = parse_manifest(_manifest(sha256_of(wheel), hashlib.sha256(payload).hexdigest()))
    done = fetch_all(reg, wheel)
    assert [m.name for m in done] == ["demo"]
    installed = models_dir / "demo" / "1.0" / "body" / "model.onnx"
    assert installed.read_bytes() == payload
    assert reg.models[0].verify() == []
    assert fetch_all(reg, wheel) == []  # idempotent: nothing to do


def test_bad_member_hash_leaves_nothing(tmp_path: Path, models_dir: Path) -> None:
    wheel = _wheel(tmp_path, b"tampered")
    reg = parse_manifest(_manifest(sha256_of(wheel), "0" * 64))
    with pytest.raises(ModelAssetError, match="does not match"):
        fetch_all(reg, wheel)
    target = models_dir / "demo" / "1.0" / "body"
    assert not any(target.iterdir())  # no half-written file or .part left behind


def test_bad_wheel_hash_refused(tmp_path: Path, models_dir: Path) -> None:
    wheel = _wheel(tmp_path, b"x")
    reg = parse_manifest(_manifest("1" * 64, hashlib.sha256(b"x").hexdigest()))
    with pytest.raises(ModelAssetError, match="refusing"):
        fetch_all(reg, wheel)


def test_offline_error_is_clear(
    tmp_path: Path, models_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A real pip run against an index nothing listens on: what a user sees offline.
    monkeypatch.setenv("PIP_INDEX_URL", "http://127.0.0.1:9/simple")
    monkeypatch.setenv("PIP_RETRIES", "0")
    monkeypatch.setenv("PIP_TIMEOUT", "2")
    monkeypatch.setenv("PIP_FIND_LINKS", "")
    monkeypatch.setenv("PIP_NO_INDEX", "")
    reg = parse_manifest(_manifest("1" * 64, "2" * 64, requirement="markerflow-no-such-pkg==1.0"))
    with pytest.raises(ModelAssetError, match="--wheel"):
        fetch_all(reg)


def test_offline_error_for_a_platform_wheel_gives_the_download_command(
    tmp_path: Path, models_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PIP_INDEX_URL", "http://127.0.0.1:9/simple")
    monkeypatch.setenv("PIP_RETRIES", "0")
    monkeypatch.setenv("PIP_TIMEOUT", "2")
    monkeypatch.setenv("PIP_FIND_LINKS", "")
    monkeypatch.setenv("PIP_NO_INDEX", "")
    text = _manifest("1" * 64, "2" * 64, requirement="markerflow-no-such-pkg==1.0").replace(
        'sha256 = "' + "1" * 64 + '"',
        'sha256 = "' + "1" * 64 + '"\nplatform = "manylinux2014_x86_64"\npython_version = "3.11"',
    )
    with pytest.raises(ModelAssetError) as info:
        fetch_all(parse_manifest(text))
    message = str(info.value)
    assert "--platform manylinux2014_x86_64 --python-version 3.11" in message
    assert "--wheel PATH/demo-1.0-py3-none-any.whl" in message


def test_a_wheel_of_no_source_is_refused(tmp_path: Path, models_dir: Path) -> None:
    stray = tmp_path / "other-2.0-py3-none-any.whl"
    stray.write_bytes(b"x")
    reg = parse_manifest(_manifest("1" * 64, "2" * 64))
    with pytest.raises(ModelAssetError, match="expected: demo-1.0-py3-none-any.whl"):
        fetch_all(reg, [stray])


TARBALL = "scope-pkg-1.0.tgz"


def _tarball(tmp_path: Path, payload: bytes, link: bool = False) -> Path:
    """An npm tarball: members under package/, as `npm pack` writes them."""
    path = tmp_path / TARBALL
    with tarfile.open(path, "w:gz") as tf:
        for name, data in (("package/weights.bin", payload), ("package/package.json", b"{}")):
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tf.addfile(info, io.BytesIO(data))
        if link:  # a link in the tarball is never followed, even at the member's name
            info = tarfile.TarInfo("package/linked.bin")
            info.type, info.linkname = tarfile.SYMTYPE, "/etc/passwd"
            tf.addfile(info)
    return path


def _npm_manifest(
    tarball_sha: str,
    file_sha: str,
    url: str = "http://127.0.0.1:9/scope-pkg-1.0.tgz",
    member: str = "package/weights.bin",
) -> str:
    # "heavy" is on request and runs with "det", a default model from a wheel.
    return f"""
schema = 1
[sources.npm]
kind = "npm-tarball"
package = "@scope/pkg@1.0"
tarball = "{TARBALL}"
url = "{url}"
sha256 = "{tarball_sha}"
[sources.demo]
kind = "pypi-wheel"
requirement = "demo==1.0"
wheel = "demo-1.0-py3-none-any.whl"
sha256 = "{"1" * 64}"
[[models]]
name = "heavy"
version = "1.0"
kind = "pose"
source = "npm"
fetch = "on-request"
detector = "det"
license = "Apache-2.0"
files = [{{ path = "weights.bin", member = "{member}", sha256 = "{file_sha}" }}]
[[models]]
name = "det"
version = "1.0"
kind = "person-detector"
source = "demo"
license = "Apache-2.0"
files = [{{ path = "det.bin", member = "demo/det.bin", sha256 = "{"2" * 64}" }}]
"""


def _only_npm(text: str) -> str:
    """The manifest without "det" (a test that leaves the wheel's model out)."""
    return text[: text.index('[[models]]\nname = "det"')].replace('detector = "det"\n', "")


def test_npm_tarball_installs_on_request_only(tmp_path: Path, models_dir: Path) -> None:
    payload = b"tflite-bytes"
    tarball = _tarball(tmp_path, payload)
    text = _npm_manifest(sha256_of(tarball), hashlib.sha256(payload).hexdigest())
    reg = parse_manifest(_only_npm(text))
    heavy = reg.get("heavy")
    assert reg.sources["npm"].archive == TARBALL and heavy.on_request
    assert fetch_all(reg, [tarball]) == []  # a plain fetch leaves an on-request model alone
    assert not heavy.requested()
    assert [m.name for m in fetch_all(reg, [tarball], names=["heavy"])] == ["heavy"]
    assert (models_dir / "heavy" / "1.0" / "weights.bin").read_bytes() == payload
    assert heavy.requested() and heavy.verify() == []
    # Fetched once, a plain fetch keeps it current: a lost file comes back.
    (models_dir / "heavy" / "1.0" / "weights.bin").write_bytes(b"corrupt")
    assert [m.name for m in fetch_all(reg, [tarball])] == ["heavy"]
    assert heavy.verify() == []


def test_npm_tampered_member_is_refused_and_leaves_nothing(
    tmp_path: Path, models_dir: Path
) -> None:
    tarball = _tarball(tmp_path, b"tampered")
    text = _npm_manifest(sha256_of(tarball), hashlib.sha256(b"original").hexdigest())
    with pytest.raises(ModelAssetError, match="heavy/weights.bin: sha256 .* does not match"):
        fetch_all(parse_manifest(_only_npm(text)), [tarball], names=["heavy"])
    assert not any((models_dir / "heavy" / "1.0").iterdir())  # no half-written file or .part


def test_npm_tampered_tarball_is_refused(tmp_path: Path, models_dir: Path) -> None:
    tarball = _tarball(tmp_path, b"x")
    text = _npm_manifest("1" * 64, hashlib.sha256(b"x").hexdigest())
    with pytest.raises(ModelAssetError, match=f"{TARBALL} has sha256 .* refusing"):
        fetch_all(parse_manifest(_only_npm(text)), [tarball], names=["heavy"])


def test_npm_link_is_not_a_member(tmp_path: Path, models_dir: Path) -> None:
    tarball = _tarball(tmp_path, b"x", link=True)
    text = _npm_manifest(sha256_of(tarball), "3" * 64, member="package/linked.bin")
    with pytest.raises(ModelAssetError, match="has no member 'package/linked.bin'"):
        fetch_all(parse_manifest(_only_npm(text)), [tarball], names=["heavy"])


def test_npm_offline_error_says_what_to_download_and_where(
    tmp_path: Path, models_dir: Path
) -> None:
    # A real HTTP request to a port nothing listens on: what a user sees offline.
    reg = parse_manifest(_only_npm(_npm_manifest("1" * 64, "2" * 64)))
    with pytest.raises(ModelAssetError) as info:
        fetch_all(reg, names=["heavy"])
    message = str(info.value)
    assert "could not download @scope/pkg@1.0 from http://127.0.0.1:9/scope-pkg-1.0.tgz" in message
    assert "run `npm pack @scope/pkg@1.0`" in message
    assert f"`markerflow models fetch heavy --tarball PATH/{TARBALL}`" in message
    assert not (models_dir / "heavy").exists()


def test_named_fetch_brings_the_detector_and_unknown_names_are_refused(
    tmp_path: Path, models_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PIP_INDEX_URL", "http://127.0.0.1:9/simple")
    monkeypatch.setenv("PIP_RETRIES", "0")
    monkeypatch.setenv("PIP_TIMEOUT", "2")
    payload = b"tflite-bytes"
    tarball = _tarball(tmp_path, payload)
    reg = parse_manifest(_npm_manifest(sha256_of(tarball), hashlib.sha256(payload).hexdigest()))
    # "det"'s wheel is not given and cannot be downloaded: the fetch names it, not only heavy.
    with pytest.raises(ModelAssetError, match="--wheel PATH/demo-1.0-py3-none-any.whl"):
        fetch_all(reg, [tarball], names=["heavy"])
    with pytest.raises(ModelAssetError, match=r"no model named 'nope'.*known: heavy, det"):
        fetch_all(reg, names=["nope"])


@pytest.mark.integration
@pytest.mark.slow
def test_fetch_converts_blazepose_and_registers_its_cards(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A wheel holding the real TFLite files at the members the manifest names.
    real = load_registry()
    wheel = tmp_path / real.sources["mediapipe-0_10_14"].archive
    entries = [real.get("blazepose-full"), real.get("blazepose-detector")]
    with zipfile.ZipFile(wheel, "w") as zf:
        for m in entries:
            zf.write(m.file(m.files[0].path), m.files[0].member)
    text = (Path(models.registry.__file__).with_name("manifest.toml")).read_text()
    text = text.replace(real.sources["mediapipe-0_10_14"].sha256, sha256_of(wheel))
    reg = parse_manifest(text)
    reg = type(reg)(tuple(m for m in reg.models if m.source == "mediapipe-0_10_14"), reg.sources)
    monkeypatch.setenv("MARKERFLOW_MODELS_DIR", str(tmp_path / "assets"))

    done = fetch_all(reg, [wheel])
    assert [m.name for m in done] == ["blazepose-full", "blazepose-detector"]
    pose = get_pose_model("blazepose-full")
    assert pose.detector == "blazepose-detector" and pose.converter == CONVERTER_VERSION
    assert pose.source.endswith(f"(sha256 {entries[0].files[0].sha256})")
    assert sha256_of(pose.model_path()) == pose.sha256
    assert get_detector_model("blazepose-detector").license == "Apache-2.0"
    assert fetch_all(reg, [wheel]) == []  # idempotent

    # A lost card is made again from the installed, checked files: no wheel needed.
    (pose.directory() / "card.json").unlink()
    assert [m.name for m in fetch_all(reg)] == ["blazepose-full"]
    assert get_pose_model("blazepose-full").sha256 == pose.sha256  # the conversion is deterministic


@pytest.mark.integration
@pytest.mark.slow
def test_fetch_converts_blazepose_heavy_from_its_npm_tarball(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A tarball holding the real heavy TFLite at the member the manifest names.
    real = load_registry()
    heavy = real.get("blazepose-heavy")
    if heavy.verify():
        pytest.skip("fetched on request: markerflow models fetch blazepose-heavy")
    source = real.sources[heavy.source]
    tarball = tmp_path / source.archive
    with tarfile.open(tarball, "w:gz") as tf:
        tf.add(heavy.file(heavy.files[0].path), heavy.files[0].member)
    det = real.get("blazepose-detector")
    wheel = tmp_path / real.sources[det.source].archive
    with zipfile.ZipFile(wheel, "w") as zf:
        zf.write(det.file(det.files[0].path), det.files[0].member)
    text = (Path(models.registry.__file__).with_name("manifest.toml")).read_text()
    text = text.replace(source.sha256, sha256_of(tarball))
    reg = parse_manifest(text.replace(real.sources[det.source].sha256, sha256_of(wheel)))
    both = ("blazepose-heavy", "blazepose-detector")
    reg = type(reg)(tuple(m for m in reg.models if m.name in both), reg.sources, reg.default_pose)
    monkeypatch.setenv("MARKERFLOW_MODELS_DIR", str(tmp_path / "assets"))

    # Named, heavy comes with its detector (from the mediapipe wheel, given here as a copy).
    done = fetch_all(reg, [tarball, wheel], names=["blazepose-heavy"])
    assert sorted(m.name for m in done) == sorted(both)
    card = get_pose_model("blazepose-heavy")
    assert card.license == "Apache-2.0" and card.converter == CONVERTER_VERSION
    assert card.detector == "blazepose-detector" and "heavy" in card.attribution
    assert card.source.endswith(f"(sha256 {heavy.files[0].sha256})")
    assert sha256_of(card.model_path()) == card.sha256
    assert fetch_all(reg) == []  # installed and converted: nothing to do, offline too
