"""A model the registry cannot give fails a pipeline step as a PipelineError, same message."""

import pytest

from models.registry import RegistryError, load_registry
from pipeline.enhancement.enhancer import load_enhancer
from pipeline.errors import ModelAssetError, PipelineError
from pipeline.model_assets import registry_errors


def test_registry_errors_become_model_asset_errors() -> None:
    with pytest.raises(ModelAssetError, match="teapot") as info:
        with registry_errors():
            load_registry().get("teapot")
    assert isinstance(info.value, PipelineError)
    assert isinstance(info.value.__cause__, RegistryError)


def test_unknown_enhancer_is_a_pipeline_error() -> None:
    with pytest.raises(PipelineError, match="no enhancer model named 'teapot'"):
        load_enhancer("teapot")


def test_not_installed_enhancer_says_how_to_fetch(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("MARKERFLOW_MODELS_DIR", str(tmp_path))
    with pytest.raises(ModelAssetError, match="markerflow models fetch"):
        load_enhancer("opencap-v0.3")
