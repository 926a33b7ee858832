"""Kinematics, underactuation (Eq. 7-5…7-9) and bundle strains (Eq. 8-3), docs/model.md §9.2, §9.3."""
import math

import mujoco
import numpy as np
import pytest

from sma_mujoco import finger
from sma_mujoco.finger import kinematics, trajectories


def test_full_stroke_gives_59_deg_at_pulley():
    """3.6 % of 66 mm = 2.376 mm → 59.19° at r = 2.3 mm.  The study's 59.04° rounds the
    travel to 2.37 mm first (2.37/2.3 rad); we compute without rounding."""
    deg = kinematics.deg_per_stroke(3.6)
    assert deg == pytest.approx(math.degrees(0.036 * 0.066 / 0.0023))
    assert abs(deg - 59.04) < 0.2


def test_gears_cover_the_human_fully_closed_angles():
    need = {"mcp": 27.3, "pip": 90.0, "dip": 75.6}  # Table 7-2
    for j, g in (("mcp", 1.0), ("pip", 1.6), ("dip", 1.3)):
        assert kinematics.deg_per_stroke(3.6, gear=g) >= need[j]


@pytest.mark.parametrize("underactuation", kinematics.UNDERACTUATION)
def test_every_posture_needs_less_than_3_6pct(underactuation):
    for name in trajectories.posture_names():
        eps = kinematics.strain_for_posture(*trajectories.posture(name).angles_deg, underactuation=underactuation)
        assert np.all(eps < 3.6) and np.all(eps >= 0), (name, eps)


@pytest.mark.parametrize("underactuation", kinematics.UNDERACTUATION)
def test_strain_for_posture_inverts(underactuation):
    rng = np.random.default_rng(1)
    for q in rng.uniform([0, 0, 0], [90, 100, 80], size=(20, 3)):
        eps = kinematics.strain_for_posture(*q, underactuation=underactuation)
        assert kinematics.posture_for_strain(eps, underactuation=underactuation) == pytest.approx(q, abs=1e-9)


def test_analytical_underactuation_is_the_default_and_model_removes_none():
    """docs/model.md §9.3 default: Eq. 7-5…7-9 removed; "model": the MuJoCo finger couples nothing."""
    q = trajectories.posture("fully_closed").angles_deg
    analytical = kinematics.strain_for_posture(*q)
    assert analytical == pytest.approx(kinematics.strain_for_posture(*q, underactuation="analytical"))
    model = kinematics.strain_for_posture(*q, underactuation="model")
    r, L = 0.0023, 0.066
    assert model == pytest.approx(np.radians(q) * r / np.array([1.0, 1.6, 1.3]) / L * 100)
    assert analytical[0] == pytest.approx(model[0]) and np.all(analytical[1:] < model[1:])
    with pytest.raises(ValueError, match="analytical"):
        kinematics.strain_for_posture(*q, underactuation="geometric")


def test_strain_for_posture_takes_trajectories():
    _, q, _, _ = trajectories.trajectory("cylindrical", "fast", dt=0.1)
    eps = kinematics.strain_for_posture(*np.degrees(q).T, underactuation="model")
    assert eps.shape == (3, q.shape[0])
    assert eps[:, -1] == pytest.approx(kinematics.strain_for_posture(25, 70, 50, underactuation="model"))


def test_underactuation_values_eq_7_5_to_7_9():
    """At r_passive = r_active the induced angle is θ − 2·sin(θ/2) (rad): 0.258° for MCP
    27.3°, 8.97° for PIP 90°; it depends on the ratio of the radii, not on r itself."""
    ua = kinematics.underactuation_deg(27.3, 90.0)
    th = math.radians(27.3)
    assert ua["pip_from_mcp"] == pytest.approx(math.degrees(th - 2 * math.sin(th / 2)))
    assert ua["pip_from_mcp"] == pytest.approx(0.2575, abs=1e-3)
    assert ua["dip_from_pip"] == pytest.approx(8.97, abs=0.01)
    assert ua["dip_total"] == pytest.approx(ua["dip_from_mcp"] + ua["dip_from_pip"])
    assert kinematics.induced_rotation_deg(27.3, 0.004, 0.004) == pytest.approx(ua["pip_from_mcp"])
    assert kinematics.induced_rotation_deg(27.3, 0.004, 0.0023) > ua["pip_from_mcp"]


def test_mujoco_tendons_change_only_with_their_own_joint(passive_finger_model):
    """Each tendon wraps its active element (moment arm r) and crosses the proximal joints
    through guides on their axes (moment arm 0): ΔL_j = −r·θ_j exactly."""
    model = passive_finger_model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    l0 = data.ten_length.copy()
    for q in ([27.3, 0, 0], [0, 90, 0], [90, 100, 80], [-20, 0, 0], [60, 45, 10]):
        data.qpos[:] = np.radians(q)
        mujoco.mj_forward(model, data)
        assert data.ten_length - l0 == pytest.approx(kinematics.geometric_tendon_change_m(q), abs=1e-12)


def test_mujoco_underactuation_below_eq_7_7(passive_finger_model):
    """MuJoCo's induced rotations (bundles locked, proximal joint turned) vs Eq. 7-7…7-9.

    The study's passive elements are meant to decouple the joints; the MJCF realises that
    with guides on the axes, so MuJoCo induces nothing (< 0.001°), below the analytical
    0.258° (MCP 27.3° → PIP, → DIP) and 8.97° (PIP 90° → DIP).  Eq. 7-6's chord − arc
    residual of a tendon over an element is a second-order effect that a rigid tendon
    route does not have: a route's length changes by −d·θ for a tendon at distance d from
    the axis (first order, −r·θ on an axis-centred cylinder, 0 through the axis).
    Figures side by side: models/README.md.
    """
    model = passive_finger_model
    mj = finger.measured_underactuation_deg(model)
    ua_mcp, ua_pip = kinematics.underactuation_deg(27.3), kinematics.underactuation_deg(0.0, 90.0)
    analytical = {"pip_from_mcp_27_3": ua_mcp["pip_from_mcp"], "dip_from_mcp_27_3": ua_mcp["dip_from_mcp"],
                  "dip_from_pip_90": ua_pip["dip_from_pip"]}
    for key, value in mj.items():
        assert abs(value) < 1e-3 and abs(value) < analytical[key], key
    # the model-consistent strain references therefore need no correction
    q = finger.induced_rotations_deg(model, [27.3, None, None])
    assert q == pytest.approx([27.3, 0.0, 0.0], abs=1e-6)
