"""Design explorer: a multi-objective search of the finger's actuation design (docs/model.md §15).

``sma-finger explore CONFIG.toml`` asks the sizing question the other way round:
*which actuation design gives the most fatigue-safe grip force and the fastest grip
and release within the power and palm-space budget?*  An Optuna study
(:mod:`.study`, :mod:`.storage`, :mod:`.sampler`, :mod:`.workers`: MOTPE by default,
trials in an SQLite or any SQLAlchemy database, resumable, parallel workers, Ray) draws
designs from a design space (:mod:`.config`: wires per bundle, gear ratios, pulley radius, bundle length, wire diameter,
controller variant, cooling assist per bundle), measures each by running the model
(:mod:`.evaluate`: the tip-force benchmark and the closed-loop grip cycles), and
reports the Pareto front against the study's 15/18/45 design (:mod:`.report`).
``docs/model.md`` §15 describes the method and its numbers.

Modules: ``config`` (TOML schema, located errors), ``design`` (how a trial draws a
design; the design itself is :mod:`sma_mujoco.finger.design`), ``evaluate`` (objectives,
constraints, cached controller models), ``study`` (creating and resuming the Optuna study)
with ``storage`` (the database, lost trials), ``sampler`` (MOTPE / NSGA-II, per-trial seeds)
and ``workers`` (the objective, worker processes, Ray), ``report`` (front, files), ``run``
(the whole run); the sub-command is ``sma_mujoco.cli.explore``.
"""
from __future__ import annotations
