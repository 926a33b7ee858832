"""What the simulation is used for: grip-cycle rollouts, physical limits, the tip-force
benchmark, the performance benchmark, design sweeps and their parallel runner, and the
finger bundles' controller models they run with (:mod:`.artifacts`)."""
