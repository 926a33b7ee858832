<!-- The finger in a scene: floor, lights and a fixed thumb (MuJoCo Menagerie layout:
     the model file has no floor or lights of its own).
     Open it in MuJoCo's viewer: run python -m mujoco.viewer and drop this file onto its window
     (no command-line flag here: XML forbids a double hyphen inside a comment). -->
<mujoco model="sma_finger_scene">
  <include file="finger.xml"/>

  <statistic center="0.03 0 0.16" extent="0.15"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="90" elevation="-10"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 0 1.0" dir="0 0 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane"/>
    <!-- Contact softness as the phalanges' (finger.xml, class stiff_contact).
         Fixed thumb opposing the tip/palmar posture: a 8 mm radius capsule whose end sits
         ~1 mm beyond the distal pad when the finger is at tip/palmar (15, 35, 20 deg: DH tip
         at (63.8, 48.6) mm above the palm).  Coordinates are in the palm frame at the
         default hand orientation (palm at z = 150 mm); finger.build_spec moves it with
         the hand. -->
    <body name="thumb" pos="0 0 0.15">
      <geom name="thumb" class="stiff_contact" type="capsule" fromto="0.085 0 0.085 0.058 0 0.064"
            size="0.008" rgba="0.8 0.7 0.6 1"/>
    </body>
  </worldbody>
</mujoco>
