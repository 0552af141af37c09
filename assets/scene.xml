<!-- Pick-and-place cell: the LWR4 (lwr4.xml) on a table, pick and place stations, a 5 kg
     object the suction cup grasps, a wall for the thesis obstacle cases O1/O2, and a
     human made of capsules: a torso on three slide joints with a right arm on a three-hinge
     shoulder, driven toward its scripted motion by servos of bounded force and torque
     (safe_hri_env.envs.human: the figures and their sources), so that it pushes as hard as
     a person can and yields to the robot as a body does. Every human geom is named
     human_<ISO/TS 15066 region>_<part>; safe_hri_env.envs.human maps names to regions.
     Collision classes: robot contype 1 / conaffinity 3 (its non-adjacent links collide);
     world (human, wall, table, stations) contype 2 / conaffinity 1, so robot and world
     touch and the world does not collide with itself; the object (contype 3 /
     conaffinity 3) touches both. The env adds a body "payload" to the suction cup that
     holds the object rigidly while it is grasped (safe_hri_env.envs.scene.load_model). -->
<mujoco model="safe_hri_pick_place">
  <include file="lwr4.xml"/>
  <option timestep="0.001" integrator="Euler" cone="elliptic">
    <flag eulerdamp="disable"/>
  </option>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="2048"/>
  </visual>
  <default>
    <default class="world">
      <geom contype="2" conaffinity="1" solref="0.01 1" solimp="0.9 0.95 0.001"/>
    </default>
    <default class="human">
      <!-- compliant contact: soft tissue, ~1 cm penetration at a few hundred newtons -->
      <geom type="capsule" contype="2" conaffinity="1" rgba="0.85 0.68 0.55 1"
            solref="0.02 1" solimp="0.5 0.9 0.02"/>
    </default>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.8 0.8 0.8" rgb2="0.6 0.6 0.6" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0.5 0 3" dir="0 0 -1" directional="true"/>
    <camera name="overview" pos="2.1 -1.6 1.5" xyaxes="0.6 0.8 0 -0.35 0.26 0.9"/>
    <camera name="side" pos="0.6 -2.2 0.7" xyaxes="1 0 0 0 0.2 1"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.75" material="floor" class="world" contype="0" conaffinity="0"/>
    <body name="table" pos="0.45 0 -0.02">
      <geom name="table_top" class="world" type="box" size="0.55 0.7 0.02" rgba="0.55 0.4 0.25 1"/>
    </body>
    <body name="pick_station" pos="0.5 -0.35 0.02">
      <geom name="pick_station" class="world" type="box" size="0.1 0.1 0.02" rgba="0.2 0.5 0.8 1"/>
    </body>
    <body name="place_station" pos="0.5 0.35 0.02">
      <geom name="place_station" class="world" type="box" size="0.1 0.1 0.02" rgba="0.2 0.8 0.4 1"/>
    </body>
    <body name="object" pos="0.5 -0.35 0.08">
      <freejoint name="object_free"/>
      <geom name="object" class="world" type="box" size="0.04 0.04 0.04" mass="5" rgba="0.8 0.2 0.2 1" contype="3" conaffinity="3"/>
    </body>
    <body name="wall" pos="0.5 0 0.25">
      <geom name="wall" class="world" type="box" size="0.3 0.01 0.25" rgba="0.6 0.6 0.7 0.6"/>
    </body>
    <!-- the human: the torso (chest, abdomen and pelvis: ISO/TS 15066's 40 kg effective mass)
         slides on x, y, z from its standing-away pose; the right arm (upper arm 3 kg, forearm
         2 kg, hand 0.6 kg, ISO/TS 15066's effective masses) turns about x, then z, then y at the
         shoulder, pointing down at zero. Gravity is compensated: the servos only move it. -->
    <body name="human" pos="1.7 0 0.2" gravcomp="1">
      <joint name="human_x" type="slide" axis="1 0 0" limited="false"/>
      <joint name="human_y" type="slide" axis="0 1 0" limited="false"/>
      <joint name="human_z" type="slide" axis="0 0 1" limited="false"/>
      <inertial pos="0 0 0.2" mass="40" diaginertia="1.6 1.4 0.4"/>
      <geom name="human_pelvis_pelvis" class="human" fromto="0 -0.12 -0.05 0 0.12 -0.05" size="0.12"/>
      <geom name="human_abdomen_abdomen" class="human" fromto="0 0 0.02 0 0 0.18" size="0.14"/>
      <geom name="human_chest_chest" class="human" fromto="0 -0.1 0.32 0 0.1 0.32" size="0.14"/>
      <geom name="human_neck_neck" class="human" fromto="0 0 0.46 0 0 0.56" size="0.05"/>
      <geom name="human_skull_head" class="human" type="sphere" pos="0 0 0.68" size="0.1"/>
      <geom name="human_upper_arm_left_upper_arm" class="human" fromto="0 0.22 0.42 0 0.24 0.14" size="0.045"/>
      <geom name="human_lower_arm_left_forearm" class="human" fromto="0 0.24 0.14 0 0.25 -0.12" size="0.04"/>
      <geom name="human_hand_left_hand" class="human" type="sphere" pos="0 0.25 -0.17" size="0.045"/>
      <body name="human_arm" pos="0 -0.22 0.42" gravcomp="1">
        <joint name="human_shoulder_x" type="hinge" axis="1 0 0" limited="false"/>
        <joint name="human_shoulder_z" type="hinge" axis="0 0 1" limited="false"/>
        <joint name="human_shoulder_y" type="hinge" axis="0 1 0" limited="false"/>
        <inertial pos="0 0 -0.286" mass="5.6" diaginertia="0.185 0.185 0.005"/>
        <geom name="human_upper_arm_right_upper_arm" class="human" fromto="0 0 0 0 0 -0.28" size="0.045"/>
        <geom name="human_lower_arm_right_forearm" class="human" fromto="0 0 -0.28 0 0 -0.54" size="0.04"/>
        <geom name="human_hand_right_hand" class="human" type="sphere" pos="0 0 -0.6" size="0.045"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <!-- the robot's base is bolted onto the table -->
    <exclude body1="lwr_link_0" body2="table"/>
  </contact>
  <!-- the human's servos: gains and force bounds are set by safe_hri_env.envs.scene from the
       figures of safe_hri_env.envs.human (the ranges here are placeholders); the env
       sets their targets, the policy's action drives the arm's seven motors only -->
  <actuator>
    <general name="human_x" joint="human_x" biastype="affine" forcelimited="true" forcerange="-1 1"/>
    <general name="human_y" joint="human_y" biastype="affine" forcelimited="true" forcerange="-1 1"/>
    <general name="human_z" joint="human_z" biastype="affine" forcelimited="true" forcerange="-1 1"/>
    <general name="human_shoulder_x" joint="human_shoulder_x" biastype="affine" forcelimited="true" forcerange="-1 1"/>
    <general name="human_shoulder_z" joint="human_shoulder_z" biastype="affine" forcelimited="true" forcerange="-1 1"/>
    <general name="human_shoulder_y" joint="human_shoulder_y" biastype="affine" forcelimited="true" forcerange="-1 1"/>
  </actuator>
</mujoco>
