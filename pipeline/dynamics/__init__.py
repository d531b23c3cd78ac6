"""Dynamics from kinematics: foot-ground contact (contact), a Moco tracking solve (tracking),
loads, moments and inverse dynamics (outputs), the step's body (estimate), its config (config)."""
