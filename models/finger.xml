<!--
  Prosthetic index finger of docs/model.md §9: a planar 3R chain (MCP, PIP, DIP) driven by
  three SMA bundles in the palm through gearboxes, braided tendons and 2.3 mm
  pulleys.  Units: SI (m, kg, s, rad internally; angles written in degrees).
  Provenance of every dimension: models/README.md (## Finger).

  Frames: the palm's x axis points along the extended finger, z is the volar
  (palm) side, joint axes are -y, so a POSITIVE joint angle is FLEXION and lifts
  the phalanges towards +z.  Hung palm-up (default) flexion works against
  gravity (docs/model.md §9.1 worst case).  In-plane angles psi below are measured from
  +x towards +z in the joint's frame.

  This file carries the geometry for the default parameters (pulley radius
  r = 2.3 mm); sma_mujoco/finger/model.py rewrites every r-dependent number with the
  same formulas (finger.pulley_layout) when a parameter changes, and a test
  checks that the two agree.  Bundles (SMA actuators) and their bias springs are
  added from Python (finger.build_model), because wire counts, gears and
  bundle length are sizing parameters.
-->
<mujoco model="sma_finger">
  <compiler angle="degree" autolimits="true"/>

  <!-- 0.5 ms: the stiffest mode is the 45-wire DIP bundle (~1e6 N/m at the bundle,
       5.9e5 N/m at the tendon after the 1.3:1 gear, 3.1 N·m/rad at the joint through
       r = 2.3 mm) on the distal phalanx (1.7e-6 kg·m² about DIP): ω ≈ 1.4e3 rad/s,
       ω·dt ≈ 0.7, inside the explicit-force stability limit ω·dt < 2 of MuJoCo's
       semi-implicit step.  implicitfast integrates the joint damping implicitly. -->
  <option timestep="0.0005" integrator="implicitfast"/>

  <size memory="2M"/>

  <default>
    <default class="finger">
      <!-- damping = viscous pin friction b = 0.1 N·mm·s/rad = 1e-4 N·m·s/rad (Eq. 8-4, docs/model.md §9.1).
           stiffness = joint return spring (extension), springref 0 = fully extended.
           armature = 0: the explicit bundle stiffness is stable without it at 0.5 ms (see
           <option>), and any armature would add fictitious inertia to the sizing torques. -->
      <!-- Joint stops (human ranges, docs/model.md §9.1) must be hard: a 52-wire bundle at 400 mA
           (≈ 208 N, 0.37 N·m at DIP through 1.3:1 and r = 2.3 mm) accelerates the distal phalanx
           (1.7e-6 kg·m² about DIP) at a0 ≈ 2.2e5 rad/s².  At rest on a stop MuJoCo's soft
           constraint penetrates r = (1 − d)/d · a0/k with k = 1/(d² · tc² · ζ²).  MuJoCo's
           default (tc 20 ms, d ≤ 0.95) gives r ≈ 4 rad, i.e. no stop at all.  tc = 2 ms
           (4 steps, stable for MuJoCo's solver) and d = 0.99 reached within 0.001 rad give
           k ≈ 2.6e5 s⁻² and r ≈ 0.01 rad ≈ 0.5° (tests/test_finger_model.py: < 2°). -->
      <joint type="hinge" axis="0 -1 0" damping="1e-4" armature="0" springref="0"
             solreflimit="0.002 1" solimplimit="0.95 0.99 0.001"/>
      <default class="stiff_contact">
        <!-- The contact softness of everything the finger touches: the phalanges, the scene's
             thumb, the grip objects of tasks/finger_grip.py (added through MjSpec with
             add_geom(default=spec.find_default("stiff_contact"))).  As stiff as the joint
             stops, by the derivation at <joint>: tc = 2 ms (4 steps, ζ = 1), d = 0.95 → 0.99
             within 1 mm, so k ≈ 2.6e5 s⁻² and a bundle pressing a phalanx on an object does
             not sink it in by millimetres (docs/model.md §9.1).  Sliding friction 0.8. -->
        <geom contype="1" conaffinity="1" condim="3" friction="0.8" solref="0.002 1" solimp="0.95 0.99 0.001"/>
        <pair solref="0.002 1" solimp="0.95 0.99 0.001"/>
        <equality solref="0.002 1" solimp="0.95 0.99 0.001"/>
        <default class="phalanx">
          <!-- Phalanx shells: depth 20 mm (y, docs/model.md §9.1), thickness 12 mm (z, assumed; it
               only affects contacts).  Mass/inertia come from <inertial>, not the shells.  Drawn a
               little translucent, so that the pulleys and tendons inside them show. -->
          <geom type="box" rgba="0.85 0.82 0.76 0.75"/>
        </default>
        <default class="load_cell">
          <!-- The tip-force rig (sma_mujoco/studies/tipforce.py, docs/model.md §11.3): its
               load-cell contact pair and the fixture's joint equalities, same tc, impedance
               d = 0.99 → 0.999 within 1 mm / 0.001 rad.  At rest a soft constraint gives way
               by (1 − d)/d · a0/k (<joint>), 10× less with d = 0.999: the rig deflects by
               well under a degree. -->
          <pair solimp="0.99 0.999 0.001"/>
          <equality solimp="0.99 0.999 0.001"/>
        </default>
      </default>
      <default class="pulley">
        <!-- Active/passive elements: 2.3 mm radius cylinders on the joint axis (docs/model.md §9.2),
             1 mm half-length; wrapping only, no collisions, no mass. -->
        <geom type="cylinder" size="0.0023 0.001" zaxis="0 1 0" contype="0" conaffinity="0"
              group="1" mass="0" rgba="0.75 0.75 0.8 1"/>
      </default>
      <default class="passive">
        <!-- Passive elements (docs/model.md §9.2): same 2.3 mm cylinders, drawn translucent because the
             tendon crossing them runs through their bore on the joint axis (a guide at the
             axis, see <tendon>), not around their rim. -->
        <geom type="cylinder" size="0.0023 0.001" zaxis="0 1 0" contype="0" conaffinity="0"
              group="1" mass="0" rgba="0.75 0.75 0.8 0.4"/>
      </default>
      <default class="route">
        <site size="0.0004" group="3" rgba="0.2 0.6 1 1"/>
      </default>
      <default class="pad">
        <!-- Touch-sensor volumes on the volar (+z) face of each phalanx, ±1.5 mm about the
             face and 0.5 mm wider than the 20 mm phalanx: box contacts sit on its edges
             (y = ±10 mm) and must fall inside the volume to be counted. -->
        <site type="box" group="4" rgba="1 0.3 0.3 0.3"/>
      </default>
      <default class="tendon">
        <!-- Braided PTFE tendon, drawn 0.3 mm wide. -->
        <tendon width="0.0003" rgba="0.95 0.95 0.95 1"/>
      </default>
      <default class="module">
        <geom type="box" contype="0" conaffinity="0" group="1" mass="0" rgba="0.9 0.9 0.95 0.6"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- The hand mount: 150 mm above the floor of scene.xml.  finger.build_spec turns
         this body to change the hand orientation. -->
    <body name="palm" pos="0 0 0.15" childclass="finger">
      <!-- Palm shell x in [-100, -6] mm (a 94 mm palm holding the 66 mm bundles),
           y ±13 mm, z in [-10, 8] mm; translucent so the bundles show. -->
      <geom name="palm" type="box" pos="-0.053 0 -0.001" size="0.047 0.013 0.009"
            contype="1" conaffinity="1" rgba="0.6 0.6 0.65 0.35" mass="0"/>
      <inertial pos="-0.053 0 0" mass="0.05" diaginertia="1e-5 4e-5 4e-5"/>

      <!-- Palm modules (docs/model.md §9.2): two PTFE blocks; the wrist block (x = -93 mm) holds the
           fixed ends, the sliding block (x = -24 mm) the finger ends.  Bundle length
           66 mm = -24 - (-90) mm.  Bundles sit at y = -6 (MCP), 0 (PIP), +6 mm (DIP),
           z = 1.5 mm, the height of the tendon guides. -->
      <geom name="wrist_block" class="module" pos="-0.093 0 0.0015" size="0.003 0.011 0.004"/>
      <geom name="sliding_block" class="module" pos="-0.021 0 0.0015" size="0.003 0.011 0.004"/>
      <geom name="mcp_bundle" class="module" type="capsule" fromto="-0.090 -0.006 0.0015 -0.024 -0.006 0.0015"
            size="0.0012" rgba="0.95 0.55 0.1 1"/>
      <geom name="pip_bundle" class="module" type="capsule" fromto="-0.090 0 0.0015 -0.024 0 0.0015"
            size="0.0012" rgba="0.95 0.55 0.1 1"/>
      <geom name="dip_bundle" class="module" type="capsule" fromto="-0.090 0.006 0.0015 -0.024 0.006 0.0015"
            size="0.0012" rgba="0.95 0.55 0.1 1"/>
      <!-- Miniature gearboxes between bundle and tendon (1:1, 1.6:1, 1.3:1 by default;
           the ratio itself is the actuator gear 1/G set from Python). -->
      <geom name="mcp_gearbox" class="module" pos="-0.014 -0.006 0.0015" size="0.002 0.0025 0.0025" rgba="0.4 0.4 0.45 1"/>
      <geom name="pip_gearbox" class="module" pos="-0.014 0 0.0015" size="0.002 0.0025 0.0025" rgba="0.4 0.4 0.45 1"/>
      <geom name="dip_gearbox" class="module" pos="-0.014 0.006 0.0015" size="0.002 0.0025 0.0025" rgba="0.4 0.4 0.45 1"/>

      <!-- Tendon origins at the gearbox outputs. -->
      <site name="mcp_origin" class="route" pos="-0.012 -0.006 0.0015"/>
      <site name="pip_origin" class="route" pos="-0.012 0 0.0015"/>
      <site name="dip_origin" class="route" pos="-0.012 0.006 0.0015"/>

      <!-- Guides before the MCP elements: 6 mm proximal of the joint, 1.5 mm volar
           (below r = 2.3 mm, so every tendon lies on its element over the whole range).
           Incoming tangent point on each element: psi = 180 - atan(1.5/6) - acos(2.3/6.185)
           = 97.8 deg, fixed in the palm frame. -->
      <site name="mcp_in" class="route" pos="-0.006 -0.006 0.0015"/>
      <site name="pip_in_mcp" class="route" pos="-0.006 0 0.0015"/>
      <site name="dip_in_mcp" class="route" pos="-0.006 0.006 0.0015"/>
      <!-- Side site on the volar side (r + 1 mm = 3.3 mm) chooses the volar wrap. -->
      <site name="mcp_side" class="route" pos="0 -0.006 0.0033"/>
      <!-- MCP: 2 passive elements (for the PIP and DIP tendons), fixed to the palm side of the pin.
           The tendons cross MCP through guides ON the joint axis (the elements' bore), so their
           length does not change with MCP: the joints are decoupled (README: underactuation). -->
      <geom name="mcp_passive_pip" class="passive" pos="0 0 0"/>
      <geom name="mcp_passive_dip" class="passive" pos="0 0.006 0"/>
      <site name="pip_guide_mcp" class="route" pos="0 0 0"/>
      <site name="dip_guide_mcp" class="route" pos="0 0.006 0"/>

      <body name="proximal" pos="0 0 0">
        <!-- MCP: human range -20..90 deg (docs/model.md §9.1); return spring 20 N·mm/rad [default]. -->
        <joint name="mcp" range="-20 90" stiffness="0.02"/>
        <!-- 7.79 g, 4.91e-6 kg·m² about the centre (Table 7-1); centre of mass at mid-length
             a1/2 = 21 mm (assumed).  Only Iyy (flexion axis) is published; Ixx, Izz are set
             equal to it (satisfies the triangle inequality, no effect on planar motion). -->
        <inertial pos="0.021 0 0" mass="0.00779" diaginertia="4.91e-6 4.91e-6 4.91e-6"/>
        <!-- a1 = 42 mm (DH table, docs/model.md §9.1). -->
        <geom name="proximal" class="phalanx" pos="0.021 0 0" size="0.021 0.01 0.006"/>
        <site name="proximal_pad" class="pad" pos="0.021 0 0.006" size="0.017 0.0105 0.0015"/>
        <!-- MCP active element (1 active), fixed to the proximal phalanx. -->
        <geom name="mcp_pulley" class="pulley" pos="0 -0.006 0" rgba="0.9 0.7 0.2 1"/>
        <!-- Tendon end on the active element's rim: radius r + 0.3 mm = 2.6 mm,
             psi = -45 deg -> (2.6 cos45, 2.6 sin(-45)) = (1.8385, -1.8385) mm.  Outgoing
             tangent psi = -45 + acos(2.3/2.6) = -17.2 deg, so each tendon wraps
             97.8 + 17.2 = 115 deg at extension, and still 15 deg at the largest flexion
             (PIP 100 deg): the wrap, hence the moment arm r, holds over every range. -->
        <site name="mcp_anchor" class="route" pos="0.0018385 -0.006 -0.0018385"/>
        <!-- Guides before the PIP elements: a1 - 6 mm = 36 mm, 1.5 mm volar. -->
        <site name="pip_in" class="route" pos="0.036 0 0.0015"/>
        <site name="dip_in_pip" class="route" pos="0.036 0.006 0.0015"/>
        <site name="pip_side" class="route" pos="0.042 0 0.0033"/>
        <!-- PIP: 1 passive element (for the DIP tendon), crossed through its bore on the axis. -->
        <geom name="pip_passive_dip" class="passive" pos="0.042 0.006 0"/>
        <site name="dip_guide_pip" class="route" pos="0.042 0.006 0"/>

        <body name="intermediate" pos="0.042 0 0">
          <!-- PIP: human range 0..100 deg; return spring 10 N·mm/rad [default]. -->
          <joint name="pip" range="0 100" stiffness="0.01"/>
          <!-- 3.50 g, 9.5e-7 kg·m² (Table 7-1); centre at a2/2 = 13 mm. -->
          <inertial pos="0.013 0 0" mass="0.0035" diaginertia="9.5e-7 9.5e-7 9.5e-7"/>
          <!-- a2 = 26 mm. -->
          <geom name="intermediate" class="phalanx" pos="0.013 0 0" size="0.013 0.01 0.006"/>
          <site name="intermediate_pad" class="pad" pos="0.013 0 0.006" size="0.010 0.0105 0.0015"/>
          <!-- PIP active element. -->
          <geom name="pip_pulley" class="pulley" pos="0 0 0" rgba="0.9 0.7 0.2 1"/>
          <site name="pip_anchor" class="route" pos="0.0018385 0 -0.0018385"/>
          <!-- Guide before the DIP element: a2 - 6 mm = 20 mm. -->
          <site name="dip_in" class="route" pos="0.020 0.006 0.0015"/>
          <site name="dip_side" class="route" pos="0.026 0.006 0.0033"/>

          <body name="distal" pos="0.026 0 0">
            <!-- DIP: human range 0..80 deg; return spring 5 N·mm/rad [default]. -->
            <joint name="dip" range="0 80" stiffness="0.005"/>
            <!-- 3.42 g, 1.41e-6 kg·m² (Table 7-1); centre at a3/2 = 9.5 mm. -->
            <inertial pos="0.0095 0 0" mass="0.00342" diaginertia="1.41e-6 1.41e-6 1.41e-6"/>
            <!-- a3 = 19 mm. -->
            <geom name="distal" class="phalanx" pos="0.0095 0 0" size="0.0095 0.01 0.006"/>
            <site name="distal_pad" class="pad" pos="0.0095 0 0.006" size="0.007 0.0105 0.0015"/>
            <!-- The DH end point (x = a3) and a 5 mm touch volume around the fingertip. -->
            <site name="tip" class="route" pos="0.019 0 0"/>
            <site name="tip_pad" class="pad" type="sphere" pos="0.019 0 0" size="0.007"/>
            <!-- DIP active element. -->
            <geom name="dip_pulley" class="pulley" pos="0 0.006 0" rgba="0.9 0.7 0.2 1"/>
            <site name="dip_anchor" class="route" pos="0.0018385 0.006 -0.0018385"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- Proximal and distal shells overlap in fully closed postures; the real parts are
         relieved there. -->
    <exclude body1="proximal" body2="distal"/>
  </contact>

  <tendon>
    <!-- Each tendon: gearbox output -> guide -> [through the bore of the passive element of
         every joint it crosses, a guide on that joint's axis] -> its joint's active element,
         which it wraps on the volar side and where it ends on the rim.  Length change:
         -r·theta of its own joint only (moment arm r); a guide on an axis has zero moment arm,
         so a proximal rotation leaves a distal tendon's length unchanged (the passive
         elements decouple the joints, README: underactuation). -->
    <spatial name="mcp_tendon" class="tendon">
      <site site="mcp_origin"/>
      <site site="mcp_in"/>
      <geom geom="mcp_pulley" sidesite="mcp_side"/>
      <site site="mcp_anchor"/>
    </spatial>
    <spatial name="pip_tendon" class="tendon">
      <site site="pip_origin"/>
      <site site="pip_in_mcp"/>
      <site site="pip_guide_mcp"/>
      <site site="pip_in"/>
      <geom geom="pip_pulley" sidesite="pip_side"/>
      <site site="pip_anchor"/>
    </spatial>
    <spatial name="dip_tendon" class="tendon">
      <site site="dip_origin"/>
      <site site="dip_in_mcp"/>
      <site site="dip_guide_mcp"/>
      <site site="dip_in_pip"/>
      <site site="dip_guide_pip"/>
      <site site="dip_in"/>
      <geom geom="dip_pulley" sidesite="dip_side"/>
      <site site="dip_anchor"/>
    </spatial>
  </tendon>

  <sensor>
    <jointpos name="mcp_angle" joint="mcp"/>
    <jointpos name="pip_angle" joint="pip"/>
    <jointpos name="dip_angle" joint="dip"/>
    <jointvel name="mcp_velocity" joint="mcp"/>
    <jointvel name="pip_velocity" joint="pip"/>
    <jointvel name="dip_velocity" joint="dip"/>
    <!-- Tendon lengths: bundle strain = (L0 - L) / (G · bundle length). -->
    <tendonpos name="mcp_tendon_length" tendon="mcp_tendon"/>
    <tendonpos name="pip_tendon_length" tendon="pip_tendon"/>
    <tendonpos name="dip_tendon_length" tendon="dip_tendon"/>
    <!-- Actuator (bundle) force transmitted to each tendon. -->
    <tendonactuatorfrc name="mcp_tendon_force" tendon="mcp_tendon"/>
    <tendonactuatorfrc name="pip_tendon_force" tendon="pip_tendon"/>
    <tendonactuatorfrc name="dip_tendon_force" tendon="dip_tendon"/>
    <touch name="proximal_touch" site="proximal_pad"/>
    <touch name="intermediate_touch" site="intermediate_pad"/>
    <touch name="distal_touch" site="distal_pad"/>
    <touch name="tip_touch" site="tip_pad"/>
    <framepos name="tip_position" objtype="site" objname="tip" reftype="xbody" refname="palm"/>
  </sensor>
</mujoco>
