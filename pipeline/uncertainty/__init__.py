"""The uncertainty step: how far to trust each joint angle of a run (pipeline.uncertainty.step)."""
