"""The SMA bundle as a MuJoCo actuator (``docs/model.md`` §5), one module per job.

:mod:`.params` (the layout of its parameters in ``actuator_user`` and its state in
``mjData.act``) -> :mod:`.kernel` (one physics step and the force, compiled) ->
:mod:`.callbacks` (the native MuJoCo callbacks and ``install``) with :mod:`.mjlayout`
(the mjModel/mjData field offsets they read, laid out from ``mujoco.introspect`` and
checked against the running library); :mod:`.mjcf` (adding bundles to a spec,
finalizing the compiled model) and :mod:`.readout` (readouts, current checks, state).
"""
