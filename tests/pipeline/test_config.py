"""RunConfig: one validator for a whole document, limits from one table, one camera subset."""

from __future__ import annotations

from dataclasses import is_dataclass, replace

import pytest

from pipeline.config import (
    LIMITS,
    FieldSpec,
    RunConfig,
    default_of,
    field_specs,
    help_text,
    select_cameras,
)
from pipeline.errors import ConfigError, PipelineError


def test_to_dict_and_from_dict_round_trip_leaving_out_the_resource() -> None:
    config = RunConfig.from_dict({"filter": {"cutoff_hz": 8}, "selection": {"cameras": ["a", "b"]}})
    doc = config.to_dict()
    assert "ik_workers" not in doc
    assert doc["filter"]["cutoff_hz"] == 8.0 and doc["selection"]["cameras"] == ["a", "b"]
    assert doc["ik"]["task_weights"] == [["L5_S1_Flex_Ext", 0.0]]  # JSON types only
    again = RunConfig.from_dict(doc)
    assert again == config and again.to_dict() == doc
    assert replace(config, ik_workers=7).to_dict() == doc


@pytest.mark.parametrize(
    ("doc", "path", "words"),
    [
        ({"filter_cutoff_hz": 8}, "filter_cutoff_hz", "unknown setting"),
        ({"filter": {"cutof_hz": 8}}, "filter.cutof_hz", "cutoff_hz"),
        ({"filter": {"cutoff_hz": 0}}, "filter.cutoff_hz", "> 0 and <= 500"),
        ({"filter": {"cutoff_hz": 501}}, "filter.cutoff_hz", "<= 500"),
        ({"filter": {"cutoff_hz": float("nan")}}, "filter.cutoff_hz", "finite"),
        ({"filter": {"cutoff_hz": True}}, "filter.cutoff_hz", "number"),
        ({"filter": {"order": 3}}, "filter", "even"),
        ({"sync": {"method": "fast"}}, "sync.method", "'auto'"),
        ({"triangulation": {"views": {"left_right": {"passes": 0}}}}, "", ">= 1"),
        ({"selection": {"cameras": "cam0"}}, "selection.cameras", "list"),
        ({"ik_workers": 4}, "ik_workers", "unknown"),
        ({"pose": "stub"}, "pose", "object"),
    ],
)
def test_a_bad_document_is_refused_naming_the_key_path(doc: dict, path: str, words: str) -> None:
    with pytest.raises(ConfigError, match=words) as caught:
        RunConfig.from_dict(doc)
    assert isinstance(caught.value, PipelineError)
    if path:
        assert caught.value.path == path


def test_defaults_and_help_come_from_the_config() -> None:
    assert default_of("filter.cutoff_hz") == RunConfig().filter.cutoff_hz
    assert help_text("filter.cutoff_hz").endswith("(> 0 and <= 500)")
    assert all(path.split(".")[0] in RunConfig().to_dict() for path in LIMITS)


def test_the_camera_subset_keeps_calibration_order() -> None:
    assert select_cameras(["c0", "c1", "c2"], []) == ("c0", "c1", "c2")
    assert select_cameras(["c0", "c1", "c2"], ["c2", "c0"]) == ("c0", "c2")
    with pytest.raises(ConfigError, match=r"unknown camera\(s\) \['c7'\]"):
        select_cameras(["c0", "c1"], ["c0", "c7"])
    with pytest.raises(ConfigError, match="at least 2 cameras") as caught:
        select_cameras(["c0", "c1"], ["c0"])
    assert caught.value.path == "selection.cameras"


def _numeric_specs(cls: type = RunConfig, prefix: str = "") -> list[FieldSpec]:
    out = []
    for spec in field_specs(cls, prefix):
        if is_dataclass(spec.type):
            out += _numeric_specs(spec.type, f"{spec.path}.")
        elif spec.type in (int, float, int | None, float | None):
            out.append(spec)
    return out


def test_every_numeric_setting_is_bounded_on_both_sides() -> None:
    """-1e308 and 1e10 were accepted by fields with one bound or none (issue 27)."""
    specs = _numeric_specs()
    assert len(specs) > 30
    for spec in specs:
        lim = spec.limits
        assert (lim.gt, lim.ge) != (None, None) and (lim.lt, lim.le) != (None, None), spec.path
        head, *middle, leaf = spec.path.split(".")
        for absurd in (-1e308, 1e308):
            doc: dict = {leaf: absurd if spec.type in (float, float | None) else int(absurd)}
            for key in reversed([head, *middle]):
                doc = {key: doc}
            with pytest.raises(ConfigError, match="must be") as caught:
                RunConfig.from_dict(doc)
            assert caught.value.path == spec.path


@pytest.mark.parametrize(
    ("doc", "path", "words"),
    [
        ({"scaling": {"min_factor": 5, "max_factor": 0.1}}, "scaling", "below max_factor 0.1"),
        ({"scaling": {"min_factor": 1.2, "max_factor": 1.2}}, "scaling", "below max_factor"),
        (
            {"scaling": {"static_window": {"min_window_s": 2, "window_s": 1}}},
            "scaling.static_window",
            "at most window_s 1",
        ),
        (
            {"scaling": {"static_window": {"start_threshold_mm": 20, "max_threshold_mm": 15}}},
            "scaling.static_window",
            "at most max_threshold_mm 15",
        ),
        ({"ik": {"task_weights": [["pelvis_tx", -1.0]]}}, "ik", "pelvis_tx's weight -1"),
        ({"ik": {"task_weights": [["pelvis_tx", 1e300]]}}, "ik", "<= 1e\\+06"),
    ],
)
def test_settings_that_contradict_each_other_are_refused(doc: dict, path: str, words: str) -> None:
    with pytest.raises(ConfigError, match=words) as caught:
        RunConfig.from_dict(doc)
    assert caught.value.path == path


def test_the_defaults_keep_their_own_invariants() -> None:
    assert RunConfig.from_dict(RunConfig().to_dict()) == RunConfig()
    RunConfig.from_dict({"scaling": {"min_factor": 0.9, "max_factor": 1.1}})
    RunConfig.from_dict({"scaling": {"static_window": {"min_window_s": 1, "window_s": 1}}})
