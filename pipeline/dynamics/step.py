"""The dynamics step: after IK, ground reaction forces and joint moments by tracking the trial's
kinematics with Moco on the scaled model (pipeline.dynamics.estimate), in the trial's folder as
``dynamics_*`` files and ``dynamics.json``. Only in the plan when ``dynamics.mode`` is not
"off" (pipeline.run.steps), so a run without dynamics is as it was."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pipeline.config import RunConfig
from pipeline.dynamics.estimate import estimate_dynamics
from pipeline.outputs import scaled_model_path, subject_height_m, trial_dir
from pipeline.session import Session, TrialSpec

#: The files' stem in the trial's folder (the ExternalLoads XML names its .mot by this name).
NAME = "dynamics"
RESULT_FILE = f"{NAME}.json"


def step_dynamics(
    session: Session, trial: TrialSpec, out: Path, config: RunConfig, model: Path | None = None
) -> dict[str, Any]:
    """``kinematics.mot`` + the scaled model -> ``dynamics_grf.mot`` (+ ``.xml``),
    ``dynamics_moments.sto``, ``dynamics_id.sto`` and ``dynamics.json``; DynamicsError (the
    step fails, the kinematics stay) when the solve does not converge."""
    tdir = trial_dir(out, trial)
    height_m = subject_height_m(out, session.subject.height_m)
    result = estimate_dynamics(
        model or scaled_model_path(out),
        tdir / "kinematics.mot",
        config.dynamics,
        tdir,
        name=NAME,
        height_m=height_m,
    )
    recorded = json.loads(result.summary_json.read_text())
    recorded.pop("series")  # the plots' data stays in dynamics.json
    recorded.pop("config")  # the report has the run's config
    return {"mode": config.dynamics.mode, **recorded, "seconds": result.seconds}
