"""The SMA bundle as a MuJoCo actuator (``docs/model.md`` §5).

:mod:`.actuator` (parameter and state layout, the compiled callbacks, building bundles into
a spec, readouts) and :mod:`.mjlayout` (the mjModel/mjData field offsets the callbacks
read, laid out from ``mujoco.introspect`` and checked against the running library).
"""
