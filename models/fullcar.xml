<!--
  Nonlinear 7-degree-of-freedom full-vehicle model of
  Q. Zhu and M. Ishitobi, "Chaotic vibration of a nonlinear full-vehicle model",
  Int. J. Solids and Structures 43 (2006) 747-759, as corrected in shared/SPEC.md.

  Every number of the paper's Table 1 lives in this file, and this file is the single source of the
  defaults of fullcar_mj.Params:
    masses and inertias      <inertial> of the chassis and of the four wheels
    a, b, s (geometry)       positions of the corner sites on the chassis (x = +a front, -b rear,
                             y = +-s/2); the wheel bodies sit under them
    g                        <option gravity>
    force laws and road      <custom> numerics (SI units; angles in degrees)

  Generalized coordinates are measured from the static equilibrium: qpos = 0 is the rest state
  under gravity. The spring, damper and tire forces are NOT MuJoCo elements: the compiled passive
  callback of fullcar_mj (mjcb_passive) adds them as generalized forces, reading its parameters from
  this model. Without that callback the car simply falls under gravity.

  Joint order on the chassis is slide z, hinge y (pitch), hinge x (roll), with diagonal inertia
  (I_phi, I_th, I_th): with this order and yaw inertia equal to pitch inertia the rotational kinetic
  energy is exactly 1/2 (I_phi dphi^2 + I_th dtheta^2), so MuJoCo's mass matrix is the paper's
  constant diagonal (see docs/model.md).

  Layout read by the callback (checked by fullcar_mj.model.check_layout): numerics 0-3 are
  fullcar, suspension, tire, road; sites 0-3 are the corners fl, fr, rl, rr and sites 4-7 the hubs
  in the same order; dofs are heave, pitch, roll, then the wheels fl, fr, rl, rr.
-->
<mujoco model="fullcar">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>

  <!-- timestep = 1 / (f * 128): 128 RK4 steps per forcing period at the default f = 3.2 Hz -->
  <option timestep="0.00244140625" integrator="RK4" gravity="0 0 -9.81">
    <!-- No contacts, limits, equality constraints or joint springs exist: skip those stages. (Never
         disable damper too: with both spring and damper off MuJoCo skips mj_passive, callback
         included.) -->
    <flag contact="disable" constraint="disable" spring="disable"/>
  </option>

  <custom>
    <!-- format version, kinematics (0: paper small-angle formula of SPEC 2, 1: rigid, from sites) -->
    <numeric name="fullcar" data="1 0"/>
    <!-- k_sf k_sr [N/m], n_sf n_sr, c_up c_down [N s/m] (rebound / compression, front and rear) -->
    <numeric name="suspension" data="35000 38000 1.5 1.5 1000 720"/>
    <!-- k_tf k_tr [N/m], n_tf n_tr, c_t [N s/m] -->
    <numeric name="tire" data="190000 190000 1.25 1.25 10"/>
    <!-- A [m], f [Hz], alpha [deg], beta [deg], psi0 [rad]: r_fr = A sin(2 pi f t + psi0), ... -->
    <numeric name="road" data="0.06 3.2 58 9 0"/>
  </custom>

  <visual>
    <global azimuth="135" elevation="-20"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <asset>
    <material name="body" rgba="0.75 0.15 0.12 0.85"/>
    <material name="tire" rgba="0.12 0.12 0.12 1"/>
    <material name="marker" rgba="1 0.8 0 1"/>
  </asset>

  <default>
    <geom contype="0" conaffinity="0"/>
    <site size="0.04" material="marker"/>
    <default class="wheel">
      <!-- a wheel is a vertical point mass: its inertia never enters (slide joint only) -->
      <joint type="slide" axis="0 0 1"/>
      <geom type="cylinder" size="0.33 0.11" zaxis="0 1 0" material="tire"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="ground" type="plane" size="5 4 0.1" rgba="0.85 0.85 0.8 1"/>

    <body name="chassis" pos="0 0 0.95">
      <joint name="heave" type="slide" axis="0 0 1"/>
      <joint name="pitch" type="hinge" axis="0 1 0"/>
      <joint name="roll" type="hinge" axis="1 0 0"/>
      <inertial pos="0 0 0" mass="1500" diaginertia="460 2160 2160"/>
      <geom name="body" type="box" pos="-0.15 0 0.15" size="2.0 1.45 0.3" material="body"/>
      <site name="corner_fl" pos="1.4 1.5 0"/>
      <site name="corner_fr" pos="1.4 -1.5 0"/>
      <site name="corner_rl" pos="-1.7 1.5 0"/>
      <site name="corner_rr" pos="-1.7 -1.5 0"/>
    </body>

    <body name="wheel_fl" pos="1.4 1.5 0.33" childclass="wheel">
      <joint name="wheel_fl"/>
      <inertial pos="0 0 0" mass="59" diaginertia="1 1 1"/>
      <geom name="wheel_fl"/>
      <site name="hub_fl"/>
    </body>
    <body name="wheel_fr" pos="1.4 -1.5 0.33" childclass="wheel">
      <joint name="wheel_fr"/>
      <inertial pos="0 0 0" mass="59" diaginertia="1 1 1"/>
      <geom name="wheel_fr"/>
      <site name="hub_fr"/>
    </body>
    <body name="wheel_rl" pos="-1.7 1.5 0.33" childclass="wheel">
      <joint name="wheel_rl"/>
      <inertial pos="0 0 0" mass="59" diaginertia="1 1 1"/>
      <geom name="wheel_rl"/>
      <site name="hub_rl"/>
    </body>
    <body name="wheel_rr" pos="-1.7 -1.5 0.33" childclass="wheel">
      <joint name="wheel_rr"/>
      <inertial pos="0 0 0" mass="59" diaginertia="1 1 1"/>
      <geom name="wheel_rr"/>
      <site name="hub_rr"/>
    </body>
  </worldbody>
</mujoco>
