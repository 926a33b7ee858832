"""Calibration of the plant to a lab's own wire (``docs/model.md`` §16): measured test-bed traces
in, a material TOML out.

Modules: :mod:`.traces` (the CSV, read once and checked), :mod:`.parameters` (the constants a
fit can free), :mod:`.fit` (replay through the simulated test bed, bounded least squares,
standard errors and correlations, the material TOML), :mod:`.synthetic` (traces from the
project's own rig, for tests and examples); the command is ``sma_mujoco.cli.calibrate``.
"""
