from typer.testing import CliRunner

from services.cli.main import app


def test_models_list_shows_verified_models() -> None:
    result = CliRunner().invoke(app, ["models", "list"], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    assert "opencap-v0.3" in result.output and "pose2sim-simple" in result.output
    assert "missing" not in result.output and "corrupt" not in result.output


def test_models_fetch_is_idempotent() -> None:
    result = CliRunner().invoke(app, ["models", "fetch"])
    assert result.exit_code == 0, result.output
    assert "already installed and verified" in result.output
