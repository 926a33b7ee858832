"""Finger kinematics: DH forward kinematics (docs/model.md §9.1), underactuation (Eq. 7-5…7-9)
and the bundle strain a posture needs (Eq. 8-3, docs/model.md §9.3).  Angles in degrees where
the name says ``_deg``; lengths in metres."""
from __future__ import annotations

import math

import numpy as np

from sma_mujoco.constants import BUNDLE_LENGTH_M

DH_A_M = (0.042, 0.026, 0.019)  # DH link lengths a1..a3, alpha = d = 0 (docs/model.md §9.1)


def forward_kinematics(q_rad, a_m=DH_A_M) -> np.ndarray:
    """Planar DH chain: positions (x, z) of MCP, PIP, DIP and the tip, shape (..., 4, 2).

    ``T = Π Rz(θ_i)·Tx(a_i)``; the DH plane's y axis is the finger's volar z axis.
    Works on a batch ``q_rad`` of shape (..., 3).
    """
    q = np.asarray(q_rad, dtype=float)
    phi = np.cumsum(q, axis=-1)
    steps = np.stack([np.asarray(a_m)[i] * np.stack([np.cos(phi[..., i]), np.sin(phi[..., i])], -1)
                      for i in range(3)], axis=-2)
    pts = np.concatenate([np.zeros(q.shape[:-1] + (1, 2)), np.cumsum(steps, axis=-2)], axis=-2)
    return pts


def contact_change_m(theta_deg, r_m):
    """Eq. 7-5/7-6: ``h − l_s`` with ``l_s = π·r·θ/180`` and ``h = r·sinθ / sin((180 − θ)/2)``.

    As printed, ``h`` (the chord 2r·sin(θ/2)) is never longer than the arc ``l_s``,
    so this is ≤ 0.
    """
    th = np.asarray(theta_deg, dtype=float)
    l_s = math.pi * r_m * th / 180.0
    h = r_m * np.sin(np.radians(th)) / np.sin(np.radians((180.0 - th) / 2.0))
    return h - l_s


def induced_rotation_deg(theta_deg, passive_radius_m=0.0023, active_radius_m=0.0023):
    """Eq. 7-7: rotation induced at the next active element, ``ΔL/(2π·r)·360°``.

    The study describes ΔL as a *lengthening* that turns the distal element in
    flexion; Eq. 7-6 as printed is ≤ 0, so we use its magnitude |h − l_s| with the
    study's sense (positive = induced flexion).  With equal radii the result
    ``(θ_rad − 2 sin(θ/2))`` in radians is independent of r; it grows with the
    passive radius only relative to the active one.
    """
    dl = np.abs(contact_change_m(theta_deg, passive_radius_m))
    return dl / (2.0 * math.pi * active_radius_m) * 360.0


def underactuation_deg(mcp_deg, pip_deg=0.0, passive_radius_m=0.0023, active_radius_m=0.0023) -> dict:
    """Induced rotations (Eq. 7-7…7-9) for proximal joints at ``mcp_deg``, ``pip_deg``.

    ``pip_from_mcp``: MCP over its passive element turns PIP; ``dip_from_mcp``: the DIP
    tendon crosses the MCP element too, compounded with the PIP rotation that MCP
    induces (Eq. 7-8); ``dip_from_pip``: PIP turns DIP; ``dip_total`` = sum (Eq. 7-9).
    """
    f = lambda th: induced_rotation_deg(th, passive_radius_m, active_radius_m)  # noqa: E731
    pip_from_mcp = f(mcp_deg)
    dip_from_mcp = f(mcp_deg) + f(pip_from_mcp)
    dip_from_pip = f(pip_deg)
    return {"pip_from_mcp": float(pip_from_mcp), "dip_from_mcp": float(dip_from_mcp),
            "dip_from_pip": float(dip_from_pip), "dip_total": float(dip_from_mcp + dip_from_pip)}


UNDERACTUATION = ("analytical", "model")


def _induced_fn(underactuation: str, rp: float, ra: float):
    """Induced rotation at a distal joint per proximal rotation, for the chosen model.

    ``"analytical"`` (docs/model.md §9.3 default): Eq. 7-7 on the passive elements.
    ``"model"``: what the MuJoCo finger produces.  Its tendons cross the proximal joints
    through guides on the joint axes (models/finger.xml), so a proximal rotation does
    not change a distal tendon's length: no induced rotation (tests/test_kinematics.py
    checks the MuJoCo tendon lengths to 1e-12 m).
    """
    if underactuation == "analytical":
        return lambda th: induced_rotation_deg(th, rp, ra)
    if underactuation == "model":
        return lambda th: 0.0 * np.asarray(th, dtype=float)
    raise ValueError(f"unknown underactuation {underactuation!r}; valid: {list(UNDERACTUATION)}")


def _active_angles_deg(mcp, pip, dip, f):
    """Angles the bundles must produce: targets minus the induced rotations (docs/model.md §9.3)."""
    return mcp, pip - f(mcp), dip - (f(mcp) + f(pip))


def strain_for_posture(mcp_deg, pip_deg, dip_deg, *, gear=(1.0, 1.6, 1.3), pulley_radius_m=0.0023,
                       passive_radius_m=0.0023, bundle_length_m=BUNDLE_LENGTH_M,
                       underactuation: str = "analytical") -> np.ndarray:
    """Bundle strains [%] for a posture (Eq. 8-3): ``ε = (π·r/180·θ/G)/L·100``, from the
    bundle's initial (extended) position, with the induced rotations removed first (docs/model.md §9.3).

    ``underactuation="analytical"`` removes Eq. 7-5…7-9 (the study's sizing; the default of docs/model.md §9.3);
    ``"model"`` removes what the MuJoCo finger actually couples (nothing: guides on the
    axes), i.e. the references a controller of this plant should track.  Works on arrays
    (a trajectory) as well as scalars.
    """
    f = _induced_fn(underactuation, passive_radius_m, pulley_radius_m)
    active = np.array(_active_angles_deg(np.asarray(mcp_deg, float), np.asarray(pip_deg, float),
                                         np.asarray(dip_deg, float), f))
    g = np.asarray(gear, dtype=float).reshape((3,) + (1,) * (active.ndim - 1))
    return (math.pi * pulley_radius_m / 180.0 * active / g) / bundle_length_m * 100.0


def posture_for_strain(strain_pct, *, gear=(1.0, 1.6, 1.3), pulley_radius_m=0.0023,
                       passive_radius_m=0.0023, bundle_length_m=BUNDLE_LENGTH_M,
                       underactuation: str = "analytical") -> np.ndarray:
    """Inverse of :func:`strain_for_posture`: joint angles [deg] from bundle strains [%]
    (first axis = bundle)."""
    eps = np.asarray(strain_pct, dtype=float)
    g = np.asarray(gear, dtype=float).reshape((3,) + (1,) * (eps.ndim - 1))
    active = eps / 100.0 * bundle_length_m * g * 180.0 / (math.pi * pulley_radius_m)
    f = _induced_fn(underactuation, passive_radius_m, pulley_radius_m)
    mcp = active[0]
    pip = active[1] + f(mcp)
    dip = active[2] + f(mcp) + f(pip)
    return np.array([mcp, pip, dip])


def deg_per_stroke(strain_pct=3.6, *, gear=1.0, pulley_radius_m=0.0023, bundle_length_m=BUNDLE_LENGTH_M) -> float:
    """Joint rotation for a bundle stroke (Table 7-2): ``ε·L·G / r`` in degrees."""
    return math.degrees(strain_pct / 100.0 * bundle_length_m * gear / pulley_radius_m)


def geometric_tendon_change_m(q_deg, pulley_radius_m=0.0023) -> np.ndarray:
    """Tendon length changes of the MJCF routing: ``−r·θ_j`` of each tendon's own joint.

    Each tendon wraps its active element (centred on its joint, moment arm r) and crosses
    the more proximal joints through guides on their axes (moment arm 0), so there is no
    coupling term: the passive elements decouple the joints.
    """
    return -pulley_radius_m * np.radians(np.asarray(q_deg, dtype=float))
