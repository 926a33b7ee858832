"""One actuation design of the finger, and how a trial draws it from the design space."""
from __future__ import annotations

import math
from dataclasses import dataclass

from sma_mujoco.studies.explore.config import (
    JOINTS,
    PRESET_OF_DIAMETER_UM,
    STUDY_DESIGN,
    DesignSpace,
    FloatVar,
    IntVar,
    parse_cooling_label,
)
from sma_mujoco.wire.materials import WireMaterial


@dataclass(frozen=True)
class Design:
    """The explorer's design variables (units as named); :meth:`finger_params` builds the finger."""

    wires: tuple[int, int, int]          # MCP, PIP, DIP
    gears: tuple[float, float, float]    # displacement ratio G per joint
    pulley_radius_mm: float              # active (and passive) elements
    bundle_length_mm: float
    diameter_um: int
    cooling: tuple[str, str, str]        # labels (config.cooling_label)
    controller: str = "apid"
    material: WireMaterial | None = None  # the wire (None: the Flexinol preset of diameter_um)

    def __post_init__(self):
        if self.material is None:
            object.__setattr__(self, "material", PRESET_OF_DIAMETER_UM[self.diameter_um])
        elif not math.isclose(self.material.diameter_m, self.diameter_um * 1e-6):
            raise ValueError(f"design: material {self.material.key} is not a {self.diameter_um} um wire")

    def finger_params(self):
        from sma_mujoco.finger import FingerParams

        return FingerParams(wires=dict(zip(JOINTS, self.wires)), gear=dict(zip(JOINTS, self.gears)),
                            pulley_radius_m=self.pulley_radius_mm / 1e3, passive_radius_m=self.pulley_radius_mm / 1e3,
                            bundle_length_m=self.bundle_length_mm / 1e3, material=self.material,
                            cooling={j: parse_cooling_label(c) for j, c in zip(JOINTS, self.cooling)})

    def to_json(self) -> dict:
        """The design as the ``explore --json`` contract writes it (keys exactly)."""
        return {"wires": list(self.wires), "gears": list(self.gears), "pulley_radius_mm": self.pulley_radius_mm,
                "bundle_length_mm": self.bundle_length_mm, "diameter_um": self.diameter_um,
                "cooling": list(self.cooling)}

    def label(self) -> str:
        w, g = "/".join(map(str, self.wires)), "/".join(f"{x:g}" for x in self.gears)
        cool = self.cooling[0] if len(set(self.cooling)) == 1 else "/".join(self.cooling)
        wire = f"{self.diameter_um} um" + ("" if self.material.is_preset else f" ({self.material.key})")
        return (f"{w} x {wire}, G {g}, r {self.pulley_radius_mm:g} mm, L {self.bundle_length_mm:g} mm, "
                f"{cool}, {self.controller}")


def study_design(controller: str = "apid", material: WireMaterial | None = None) -> Design:
    """The study's hand-sized finger: 15/18/45 × 150 µm, G 1/1.6/1.3, 2.3 mm, 66 mm, natural cooling
    (``material``: its 150 µm wire, default the preset)."""
    d = STUDY_DESIGN
    return Design(tuple(d["wires"]), tuple(d["gears"]), d["pulley_radius_mm"], d["bundle_length_mm"],
                  d["diameter_um"], tuple(d["cooling"]), controller, material)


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
