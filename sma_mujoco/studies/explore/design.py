"""How a trial draws a design from the design space (the design itself: :mod:`sma_mujoco.finger.design`)."""
from __future__ import annotations

from sma_mujoco.finger.design import Design, study_design
from sma_mujoco.studies.explore.config import JOINTS, DesignSpace, FloatVar, IntVar

__all__ = ["Design", "params_of", "study_design", "suggest"]


def _round(v: float) -> float:
    return round(float(v), 6)  # a stepped float is low + k·step in binary: 1.6000000000000003 → 1.6


def _float(trial, name: str, var: FloatVar) -> float:
    if var.fixed:
        return _round(var.low)
    return _round(trial.suggest_float(name, var.low, var.high, step=var.step))


def _int(trial, name: str, var: IntVar) -> int:
    return var.low if var.fixed else int(trial.suggest_int(name, var.low, var.high))


def _choice(trial, name: str, choices: tuple):
    return choices[0] if len(choices) == 1 else trial.suggest_categorical(name, list(choices))


def suggest(trial, space: DesignSpace) -> Design:
    """Draw a design through Optuna's ``trial.suggest_*`` (fixed variables are not suggested)."""
    wires = tuple(_int(trial, f"wires_{j}", v) for j, v in zip(JOINTS, space.wires))
    gears = tuple(_float(trial, f"gear_{j}", v) for j, v in zip(JOINTS, space.gear))
    radius = _float(trial, "pulley_radius_mm", space.pulley_radius_mm)
    length = float(_choice(trial, "bundle_length_mm", space.bundle_length_mm))
    diameter = int(_choice(trial, "diameter_um", space.diameter_um))
    cooling = tuple(_choice(trial, f"cooling_{j}", space.cooling) for j in JOINTS)
    controller = _choice(trial, "controller", space.controller)
    return Design(wires, gears, radius, length, diameter, cooling, controller, space.materials[diameter])


def params_of(design: Design, space: DesignSpace) -> dict | None:
    """The Optuna parameters that make ``suggest`` return ``design`` (for ``enqueue_trial``),
    or None when the design lies outside the space."""
    params, ok = {}, True

    def num(name, var, v):
        nonlocal ok
        inside = var.contains(v) if isinstance(var, FloatVar) else var.low <= v <= var.high
        ok &= bool(inside)
        if not var.fixed:
            params[name] = v

    def cat(name, choices, v):
        nonlocal ok
        ok &= v in choices
        if len(choices) > 1:
            params[name] = v

    for j, var, v in zip(JOINTS, space.wires, design.wires):
        num(f"wires_{j}", var, v)
    for j, var, v in zip(JOINTS, space.gear, design.gears):
        num(f"gear_{j}", var, v)
    num("pulley_radius_mm", space.pulley_radius_mm, design.pulley_radius_mm)
    cat("bundle_length_mm", space.bundle_length_mm, design.bundle_length_mm)
    cat("diameter_um", space.diameter_um, design.diameter_um)
    for j, v in zip(JOINTS, design.cooling):
        cat(f"cooling_{j}", space.cooling, v)
    cat("controller", space.controller, design.controller)
    return params if ok else None
