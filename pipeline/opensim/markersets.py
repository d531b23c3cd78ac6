"""The marker sets scaling and IK know, and their asset files: plain data, importable without
OpenSim (the CLI lists the names in its help)."""

from __future__ import annotations

from typing import Final

# The LSTM IK setup "withoutHands" is "withHands" minus the six finger tasks (RThumb, ...),
# which no enhancer output provides; everything else (weights, coordinate tasks) is identical.
#: name -> (markers XML, scaling setup XML, IK setup XML, (our name, the model's name) renames)
MARKERSET_FILES: Final[dict[str, tuple[str, str, str, tuple[tuple[str, str], ...]]]] = {
    "lstm": (
        "Markers_LSTM.xml",
        "Scaling_Setup_Pose2Sim_LSTM.xml",
        "IK_Setup_Pose2Sim_withoutHands_LSTM.xml",
        (),
    ),
    # Pose2Sim names the hip midpoint CHip; markerflow calls it midHip.
    "body25": (
        "Markers_Body25.xml",
        "Scaling_Setup_Pose2Sim_Body25.xml",
        "IK_Setup_Pose2Sim_Body25.xml",
        (("midHip", "CHip"),),
    ),
}
MARKERSETS: Final[tuple[str, ...]] = tuple(MARKERSET_FILES)
