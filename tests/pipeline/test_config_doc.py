"""docs/configuration.md is rendered from the run config and must match it."""

from __future__ import annotations

from dataclasses import is_dataclass
from pathlib import Path

import pytest

from pipeline import config_doc
from pipeline.config import LIMITS, Limits, RunConfig, field_specs
from pipeline.stage_configs import EnhancerConfig


def _leaf_paths(cls: type, prefix: str = "") -> list[str]:
    out = []
    for spec in field_specs(cls, prefix):
        if is_dataclass(spec.type):
            out += _leaf_paths(spec.type, f"{spec.path}.")
        else:
            out.append(spec.path)
    return out


def test_the_committed_page_is_current() -> None:
    committed = config_doc.DOC_PATH.read_text() if config_doc.DOC_PATH.is_file() else ""
    assert committed == config_doc.render(), (
        f"{config_doc.DOC_PATH.name} is stale (the run config changed); regenerate it with "
        f"`.venv/bin/{config_doc.REGENERATE}` and commit it"
    )


def test_every_stored_field_has_a_row() -> None:
    page = config_doc.render()
    paths = _leaf_paths(RunConfig)
    assert len(paths) > 40  # the whole tree, nested sub-configs included
    for path in paths:
        assert f"| `{path}` |" in page, path
    assert "ik_workers" not in page.split("## The tree")[1]  # a resource, not stored


def test_a_row_shows_type_default_bounds_and_description() -> None:
    page = config_doc.render()
    row = next(line for line in page.splitlines() if line.startswith("| `filter.cutoff_hz` |"))
    assert row == (
        "| `filter.cutoff_hz` | number | `12.0` | > 0 and <= 500 | Butterworth low-pass cutoff "
        "(Hz). |"
    )
    sync = next(line for line in page.splitlines() if line.startswith("| `sync.method` |"))
    assert '`"auto"` \\| `"none"` \\| `"reprojection"`' in sync
    gap = next(line for line in page.splitlines() if "`scaling.static_window.smoothing" in line)
    assert "number or null" in gap


def test_field_comments_are_read_from_the_source() -> None:
    comments = config_doc._field_comments(EnhancerConfig)
    assert comments["max_gap_s"].startswith("Keypoint gaps up to this long")
    assert "model" in comments and "intra_op_threads" in comments


def test_a_changed_limit_makes_the_page_stale(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    page = tmp_path / "configuration.md"
    assert config_doc.main(["--output", str(page)]) == 0
    assert config_doc.main(["--output", str(page), "--check"]) == 0
    monkeypatch.setitem(LIMITS, "filter.cutoff_hz", Limits(gt=0, le=250, description="cutoff"))
    assert "| > 0 and <= 250 | Cutoff. |" in config_doc.render()
    assert config_doc.main(["--output", str(page), "--check"]) == 1
    assert "regenerate it with `python -m pipeline.config_doc`" in capsys.readouterr().err
