<!-- A 7-dof arm with the kinematics and limits of the KUKA LBR iiwa 14 R820, written for this
     project from the manufacturer's published figures: link offsets 360 / 420 / 400 / 126 mm,
     joint ranges +-170, 120, 170, 120, 170, 120, 175 deg, peak torques 320, 320, 176, 176,
     110, 40, 40 N m (the speeds are in safe_hri_env.envs.iiwa). The masses are round figures
     for a 30 kg arm, the inertias MuJoCo's own from the capsules. Torque motors (gear 1), joint
     damping and armature, no collision geometry: the arm touches nothing, so the filter's
     period model is exact. Not a KUKA model: a second arm to show the filter is not tied to
     the LWR4. -->
<mujoco model="iiwa14">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler"/>
  <default>
    <default class="iiwa">
      <joint type="hinge" limited="true" damping="0.5" armature="0.1"/>
      <geom type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.85 1"/>
      <motor ctrllimited="true" gear="1"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <body name="iiwa_link_0">
      <geom class="iiwa" type="cylinder" size="0.1 0.075" pos="0 0 0.075" mass="5"/>
      <body name="iiwa_link_1" pos="0 0 0.1575">
        <joint name="iiwa_j1" class="iiwa" axis="0 0 1" range="-2.96706 2.96706"/>
        <geom class="iiwa" fromto="0 0 0 0 0 0.2025" size="0.075" mass="4.0"/>
        <body name="iiwa_link_2" pos="0 0 0.2025">
          <joint name="iiwa_j2" class="iiwa" axis="0 1 0" range="-2.094395 2.094395"/>
          <geom class="iiwa" fromto="0 0 0 0 0 0.2045" size="0.075" mass="4.0"/>
          <body name="iiwa_link_3" pos="0 0 0.2045">
            <joint name="iiwa_j3" class="iiwa" axis="0 0 1" range="-2.96706 2.96706"/>
            <geom class="iiwa" fromto="0 0 0 0 0 0.2155" size="0.07" mass="3.0"/>
            <body name="iiwa_link_4" pos="0 0 0.2155">
              <joint name="iiwa_j4" class="iiwa" axis="0 -1 0" range="-2.094395 2.094395"/>
              <geom class="iiwa" fromto="0 0 0 0 0 0.1845" size="0.07" mass="2.7"/>
              <body name="iiwa_link_5" pos="0 0 0.1845">
                <joint name="iiwa_j5" class="iiwa" axis="0 0 1" range="-2.96706 2.96706" armature="0.05"/>
                <geom class="iiwa" fromto="0 0 0 0 0 0.2155" size="0.065" mass="1.7"/>
                <body name="iiwa_link_6" pos="0 0 0.2155">
                  <joint name="iiwa_j6" class="iiwa" axis="0 1 0" range="-2.094395 2.094395" armature="0.05"/>
                  <geom class="iiwa" fromto="0 0 0 0 0 0.081" size="0.06" mass="1.8"/>
                  <body name="iiwa_link_7" pos="0 0 0.081">
                    <joint name="iiwa_j7" class="iiwa" axis="0 0 1" range="-3.054326 3.054326" armature="0.05"/>
                    <geom class="iiwa" fromto="0 0 0 0 0 0.045" size="0.045" mass="0.3"/>
                    <site name="iiwa_flange" pos="0 0 0.045" size="0.01"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <site name="target" pos="0.5 0 0.6" size="0.02" rgba="0 1 0 1"/>
  </worldbody>
  <actuator>
    <motor name="iiwa_m1" class="iiwa" joint="iiwa_j1" ctrlrange="-320 320"/>
    <motor name="iiwa_m2" class="iiwa" joint="iiwa_j2" ctrlrange="-320 320"/>
    <motor name="iiwa_m3" class="iiwa" joint="iiwa_j3" ctrlrange="-176 176"/>
    <motor name="iiwa_m4" class="iiwa" joint="iiwa_j4" ctrlrange="-176 176"/>
    <motor name="iiwa_m5" class="iiwa" joint="iiwa_j5" ctrlrange="-110 110"/>
    <motor name="iiwa_m6" class="iiwa" joint="iiwa_j6" ctrlrange="-40 40"/>
    <motor name="iiwa_m7" class="iiwa" joint="iiwa_j7" ctrlrange="-40 40"/>
  </actuator>
</mujoco>
