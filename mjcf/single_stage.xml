<!--
  Single linear motor stage test bench (the paper's one-axis model, Eqs. 1-9).

  Units: SI (m, kg, s, N). The numbers below are placeholders that
  microrobot.model.build_single_stage() overwrites from the scenario through
  mujoco.MjSpec: stage mass, travel (joint range), motor gear K_f [N/A],
  current limit [A], wafer position (initial gap) and the contact pair's
  solref/solimp, which are computed from k_e, k_s and the contact damping.

  Friction (LuGre) and force ripple are NOT MuJoCo features here: the Python
  layer computes them every physics step and writes them into qfrc_applied.
-->
<mujoco model="single_stage">
  <compiler angle="radian" autolimits="true"/>
  <!-- Horizontal axis: gravity off. Euler: the per-step forces are explicit anyway. -->
  <option timestep="1e-5" gravity="0 0 0" integrator="Euler"/>

  <visual>
    <global offwidth="800" offheight="600"/>
  </visual>

  <worldbody>
    <geom name="base" type="box" pos="0 0 -0.03" size="0.08 0.04 0.01" rgba="0.35 0.35 0.38 1"
          contype="0" conaffinity="0"/>

    <!-- The moving stage: 2 kg carriage on a slide joint along world x. -->
    <body name="stage" pos="0 0 0">
      <joint name="x" type="slide" axis="1 0 0" range="-0.05 0.05" damping="0" armature="0"/>
      <inertial pos="0 0 0" mass="2" diaginertia="0.002 0.002 0.002"/>
      <geom name="carriage" type="box" size="0.02 0.02 0.01" pos="0 0 -0.01" rgba="0.2 0.45 0.8 1"
            contype="0" conaffinity="0" mass="0"/>
      <geom name="arm" type="box" size="0.0099 0.0005 0.0005" pos="0.0199 0 0" rgba="0.7 0.7 0.7 1"
            contype="0" conaffinity="0" mass="0"/>
      <!-- Gripper tip: a 100 um sphere, so the stage-wafer contact is one point. -->
      <geom name="tip" type="sphere" size="1e-4" pos="0.0299 0 0" rgba="0.9 0.6 0.1 1"
            contype="0" conaffinity="0" mass="0"/>
      <site name="tip_site" pos="0.0299 0 0" size="1e-4"/>
    </body>

    <!-- Process wafer standing across the x axis; its -x face is at body x. -->
    <body name="wafer" pos="0.05 0 0">
      <geom name="wafer" type="box" size="0.0005 0.0375 0.0375" pos="0.0005 0 0" rgba="0.55 0.6 0.65 1"
            contype="0" conaffinity="0"/>
    </body>
  </worldbody>

  <!-- The only contact: tip against wafer, frictionless normal contact (condim 1).
       solref/solimp are set by microrobot.physics.contact from the physical stiffness. -->
  <contact>
    <pair name="tip_wafer" geom1="tip" geom2="wafer" condim="1"
          solref="-1 0" solimp="0.0001 0.0001 0.001 0.5 2"/>
  </contact>

  <actuator>
    <!-- Control = motor current u [A]; gear = force constant K_f [N/A]. -->
    <motor name="x_motor" joint="x" gear="10.4" ctrlrange="-5 5"/>
  </actuator>

  <sensor>
    <!-- The tip-wafer contact: found, force (contact frame: normal first) [N],
         penetration distance [m] (negative when penetrating), relative velocity
         (normal first, positive when separating) [m/s]. -->
    <contact name="tip_contact" geom1="tip" geom2="wafer" data="found force dist linvel" reduce="mindist"/>
  </sensor>
</mujoco>
