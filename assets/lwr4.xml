<!-- KUKA LWR4 written from reference/lwr4_parameters.md (public CAD estimates).
     7 hinge joints, published position limits, inertials, damping; capsule collision
     geoms; a flange site; torque motors (gear 1); a suction cup on the flange.
     Loadable on its own (Pinocchio builds the control model from this file) and
     included by scene.xml. -->
<mujoco model="lwr4">
  <compiler angle="radian" autolimits="true"/>
  <!-- eulerdamp off: damping is explicit, so tau = M a + b (b with D v) holds over a step -->
  <option timestep="0.001" integrator="Euler">
    <flag eulerdamp="disable"/>
  </option>
  <default>
    <default class="lwr">
      <joint type="hinge" limited="true" actuatorfrclimited="true" actuatorgravcomp="true"/>
      <!-- conaffinity 3: the links also collide with each other (MuJoCo skips a body and
           its parent) -->
      <geom type="capsule" contype="1" conaffinity="3" group="0" rgba="1 0.45 0.05 1"
            solref="0.01 1" solimp="0.9 0.95 0.001"/>
    </default>
  </default>
  <worldbody>
    <body name="lwr_link_0" pos="0 0 0">
      <inertial pos="-0.00064 0 0.04823" mass="1.2103" fullinertia="0.0026256 0.0028072 0.0030700 0 0 0"/>
      <geom name="lwr_geom_0" class="lwr" type="cylinder" size="0.07 0.05" pos="0 0 0.05" rgba="0.5 0.5 0.5 1"/>
      <body name="lwr_link_1" pos="0 0 0.102" gravcomp="1">
        <inertial pos="0 0.02333 0.11815" mass="2.3034" fullinertia="0.015608 0.015347 0.0044074 0 0 0.0031917"/>
        <joint name="a1" class="lwr" axis="0 0 1" range="-2.96706 2.96706" damping="0.2" actuatorfrcrange="-200 200"/>
        <geom name="lwr_geom_1" class="lwr" fromto="0 0 0.02 0 0 0.2085" size="0.065"/>
        <body name="lwr_link_2" pos="0 0 0.2085" gravcomp="1">
          <inertial pos="0 -0.03275 0.07366" mass="2.3034" fullinertia="0.014235 0.014132 0.0042479 0 0 0.0022809"/>
          <joint name="a2" class="lwr" axis="0 -1 0" range="-2.094395 2.094395" damping="0.18" actuatorfrcrange="-200 200"/>
          <geom name="lwr_geom_2" class="lwr" fromto="0 0 0 0 0 0.1915" size="0.065"/>
          <body name="lwr_link_3" pos="0 0 0.1915" gravcomp="1">
            <inertial pos="0 -0.02333 0.11815" mass="2.3034" fullinertia="0.015610 0.015348 0.0044071 0 0 -0.0031922"/>
            <joint name="e1" class="lwr" axis="0 0 1" range="-2.96706 2.96706" damping="0.1" actuatorfrcrange="-100 100"/>
            <geom name="lwr_geom_3" class="lwr" fromto="0 0 0.02 0 0 0.2085" size="0.06"/>
            <body name="lwr_link_4" pos="0 0 0.2085" gravcomp="1">
              <inertial pos="0 0.03274 0.07366" mass="2.3034" fullinertia="0.014234 0.014132 0.0042482 0 0 -0.0022806"/>
              <joint name="a3" class="lwr" axis="0 1 0" range="-2.094395 2.094395" damping="0.15" actuatorfrcrange="-100 100"/>
              <geom name="lwr_geom_4" class="lwr" fromto="0 0 0 0 0 0.1915" size="0.06"/>
              <body name="lwr_link_5" pos="0 0 0.1915" gravcomp="1">
                <inertial pos="0 0.02078 0.08621" mass="1.6006" fullinertia="0.0088081 0.0081352 0.0035971 0 0 0.0026144"/>
                <joint name="a4" class="lwr" axis="0 0 1" range="-2.96706 2.96706" damping="0.12" actuatorfrcrange="-100 100"/>
                <geom name="lwr_geom_5" class="lwr" fromto="0 0 0.02 0 0 0.1985" size="0.055"/>
                <body name="lwr_link_6" pos="0 0 0.1985" gravcomp="1">
                  <inertial pos="0 -0.00452 -0.00295" mass="1.4930" fullinertia="0.0029854 0.0029983 0.0032363 0 0 -2.5e-5"/>
                  <joint name="a5" class="lwr" axis="0 -1 0" range="-2.094395 2.094395" damping="0.1" actuatorfrcrange="-30 30"/>
                  <geom name="lwr_geom_6" class="lwr" fromto="0 0 -0.02 0 0 0.05" size="0.05"/>
                  <body name="lwr_link_7" pos="0 0 0.078" gravcomp="1">
                    <inertial pos="0 0 -0.01581" mass="0.10869" fullinertia="4.179e-5 4.179e-5 7.008e-5 0 0 0"/>
                    <joint name="a6" class="lwr" axis="0 0 1" range="-2.96706 2.96706" damping="0.1" actuatorfrcrange="-30 30"/>
                    <site name="flange" pos="0 0 0" size="0.01" rgba="0 0 1 1"/>
                    <!-- suction end effector: a short cup; the object is held by the weld "grasp" in scene.xml -->
                    <body name="suction_cup" pos="0 0 0" gravcomp="1">
                      <inertial pos="0 0 0.03" mass="0.2" diaginertia="1.5e-4 1.5e-4 1e-4"/>
                      <geom name="lwr_geom_cup" class="lwr" type="cylinder" fromto="0 0 0 0 0 0.06" size="0.03" rgba="0.2 0.2 0.2 1"/>
                      <site name="ee" pos="0 0 0.06" size="0.012" rgba="0 1 0 1"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <!-- the base is welded to the world, so MuJoCo's parent filter does not cover link 1 -->
    <exclude body1="lwr_link_0" body2="lwr_link_1"/>
    <!-- the capsules overestimate link 5's housing at the wrist: at a5's limits they overlap
         the cup by 2 mm where the real flange clears it -->
    <exclude body1="lwr_link_5" body2="suction_cup"/>
  </contact>
  <actuator>
    <motor name="m_a1" joint="a1" gear="1" ctrlrange="-200 200"/>
    <motor name="m_a2" joint="a2" gear="1" ctrlrange="-200 200"/>
    <motor name="m_e1" joint="e1" gear="1" ctrlrange="-100 100"/>
    <motor name="m_a3" joint="a3" gear="1" ctrlrange="-100 100"/>
    <motor name="m_a4" joint="a4" gear="1" ctrlrange="-100 100"/>
    <motor name="m_a5" joint="a5" gear="1" ctrlrange="-30 30"/>
    <motor name="m_a6" joint="a6" gear="1" ctrlrange="-30 30"/>
  </actuator>
</mujoco>
