<!--
  The microassembly robot's fixed parts and shared settings (the paper's Fig. 1).

  microrobot.robot_model.build_robot() adds, from a layout file and through
  mujoco.MjSpec: the X, Y, Z linear motor stages and the rotary stage theta in
  the layout's stacking order (tool chain under `tool_mount`, work chain under
  `work_mount`), the microgripper with its force-sensor site and probe tip, the
  wafer chuck with the 75 mm process wafer and its target sites, the parts
  tray, and the micro-parts. Units: SI.

  Friction (LuGre) and force ripple are computed by the Python layer every
  physics step and written into qfrc_applied; no joint has MuJoCo friction or
  damping.
-->
<mujoco model="microrobot">
  <!-- boundinertia: MuJoCo rejects inertias below mjMINVAL = 1e-15 kg*m^2; a 300 um silicon
       cube has 9.4e-16, so micro-parts get at least 2e-15 (their rotation is slowed, not their
       translation or weight). -->
  <compiler angle="radian" autolimits="true" boundmass="1e-12" boundinertia="2e-15"/>
  <!-- Gravity on: the Z axis carries it (the controller feeds it forward).
       Elliptic cones and impratio for the sub-millimetre parts' frictional contacts. tolerance:
       the default 1e-8 (relative improvement of the solver's cost) stops while a 63 ug part's
       micronewton contact forces are still off by enough to slip it a little every step, so
       placements drifted with the number of steps (~0.1 um per halving of dt); at 1e-12 they
       agree to 1 nm from dt = 2e-5 to 5e-6 s, for ~5 % more time per step. -->
  <option timestep="1e-5" gravity="0 0 -9.81" integrator="Euler" cone="elliptic" impratio="10" tolerance="1e-12"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <scale framelength="0.02" framewidth="0.002"/>
  </visual>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" density="0" group="1"/>
    </default>
    <!-- Micro-parts, tray and fingers: contact bit 2. solref is set from the time
         step by the builder (time-constant form, 2*dt), solimp stiff and narrow. -->
    <default class="micro">
      <geom contype="2" conaffinity="2" condim="3" friction="0.5 0.005 0.0001"
            solref="2e-5 1" solimp="0.9 0.999 1e-6 0.5 2" margin="0" gap="0"/>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 0.6" dir="0 0 -1" diffuse="0.8 0.8 0.8"/>
    <!-- Granite base; its top surface is z = 0. -->
    <geom name="base" class="visual" type="box" pos="0 0 -0.02" size="0.16 0.16 0.02" rgba="0.3 0.3 0.32 1"/>
    <!-- Where the chains start. Their positions are set by the builder. -->
    <body name="work_mount" pos="0 0 0"/>
    <body name="tool_mount" pos="0 0 0.05"/>
  </worldbody>
</mujoco>
