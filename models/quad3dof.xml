<!--
  quad3dof: the 3-DoF gimballed quadrotor test rig of "Attitude Control of a 3-DoF
  Quadrotor Platform using a Linear Quadratic Integral Differential Game Approach".

  This file is the single source of truth for mass, inertia, geometry, actuation and the
  rig's non-idealities.  models/README.md gives the source of every number.  Variants
  (ideal, added-mass, locked axes) are derived from this file by twin/model.py through
  MjSpec edits; they are never copies of it.  Visual meshes are added by twin/meshes.py
  (trimesh) from the dimensions in <custom>, so the recordings show the same geometry.

  Frames.  MuJoCo's world is z-up.  Body "base" is rotated by pi about x, so its frame is
  the paper's reference frame (x forward, y right, z down).  The gimbal chain is
  yaw (z) -> pitch (y) -> roll (x), so the three hinge angles are the ZYX Euler angles
  (psi, theta, phi) and the frame of body "quad" is the paper's body frame.
-->
<mujoco model="quad3dof">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <!-- 1 ms physics; implicitfast integrates the rotor velocity servos
       implicitly, so their stiffness does not limit the step. -->
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>

  <custom>
    <!-- Table 1 of the paper -->
    <!-- b and d are the controllers' model of the rotors (the mixer of eq. 5-8); the
         physics is the thrust curve of the actuators below -->
    <numeric name="thrust_factor_b" data="3.13e-5"/>      <!-- [N s^2/rad^2] -->
    <numeric name="drag_factor_d" data="3.2e-6"/>         <!-- [N m s^2/rad^2] -->
    <numeric name="omega_mean_rpm" data="2000"/>          <!-- [rpm] -->
    <!-- thrust curve on the commanded speed W: thrust_i = gainprm_i (W / W0)^n, the loop
         sends ctrl = (W / W0)^n.  Table 1's b Omega^2: n = 2, gainprm = b W0^2 = 2.817 N.
         W0 = 300 rad/s is the reference speed of the rig's identification -->
    <numeric name="thrust_exponent" data="2"/>             <!-- n [-] -->
    <!-- yaw drag torque on the commanded speed: drag_i = gainprm_i (W / W0)^n_d, the loop sends
         ctrl = (W / W0)^n_d to the drag actuators.  Table 1's d Omega^2: n_d = 2, gainprm =
         d W0^2 = 0.288 N m -->
    <numeric name="drag_exponent" data="2"/>               <!-- n_d [-] -->
    <numeric name="thrust_ref_speed_rad_s" data="300"/>    <!-- W0 [rad/s] -->
    <!-- rig-data/README.md: the Simulink chain saturates commands to [1300, 6000] rpm -->
    <numeric name="omega_range_rpm" data="1300 6000"/>    <!-- [rpm] -->
    <!-- first-order motor lag of the rotor speed: an assumption (no rotor speed is measured
         on the rig); identification replaces it.  The rotor spin servos use
         kv = I_rotor (exp(h / tau) - 1) / h at the step h, so each spin joint's speed lags its
         command by exactly exp(-h / tau) per step (twin/calibration.py sets kv at every build); thrust and drag follow from that speed
         (twin/rotors.py sets their controls every physics step). -->
    <numeric name="motor_tau_s" data="0.02"/>             <!-- [s] -->
    <!-- visual geometry only (twin/meshes.py) -->
    <numeric name="rotor_radius_m" data="0.1016"/>        <!-- 8 inch propeller [m] -->
    <numeric name="arm_width_m" data="0.016"/>            <!-- [m] -->
    <numeric name="pod_radius_m" data="0.014"/>           <!-- [m] -->
    <numeric name="ring_radius_m" data="0.30 0.26"/>      <!-- yaw ring, pitch ring [m] -->
    <numeric name="ring_tube_m" data="0.008"/>            <!-- [m] -->
    <numeric name="pivot_height_m" data="0.6"/>           <!-- stand height [m] -->
  </custom>

  <default>
    <default class="gimbal">
      <joint type="hinge" damping="0" armature="0" solreflimit="0.004 0.3"/>
    </default>
    <default class="rotor">
      <!-- spin axis: +z of the rotor body; rotor bodies of CCW rotors are flipped so
           that +z points up (-z_B), CW rotors keep +z = down (+z_B). -->
      <joint type="hinge" axis="0 0 1" damping="0" armature="0" limited="false"/>
    </default>
    <default class="thrust">
      <!-- ctrl = (Omega / W0)^n [-] of the rotor's (lagged) speed Omega; thrust = gainprm ctrl
           [N] along -z_B (gainprm: the thrust at W0, b W0^2 = 2.817 N for Table 1) -->
      <general dyntype="none" gaintype="fixed" gainprm="2.817" biastype="none" ctrllimited="false"/>
    </default>
    <default class="drag">
      <!-- ctrl = (Omega / W0)^n_d [-] of the rotor's speed; the drag reaction torque about z_B
           = gainprm ctrl [N m] (gainprm: the drag torque at W0, d W0^2 = 0.288 N m for Table 1);
           the gear's sign follows the spin direction (conventions.md: the reaction of a CCW
           rotor is +z_B) -->
      <general dyntype="none" gaintype="fixed" gainprm="0.288" biastype="none" ctrllimited="false"/>
    </default>
    <default class="body_damping">
      <!-- a damper about a body axis of the frame (the rotors' and the airframe's aerodynamic
           damping of the body rates, which acts about x_B, y_B, z_B, not about the hinges): torque
           -c w_axis [N m] with c = -biasprm[2] [N m s/rad] of the body rate w_axis about the site's
           axis; no control (gain 0).  0 here: identification sets it -->
      <general dyntype="none" gaintype="fixed" gainprm="0" biastype="affine" biasprm="0 0 0" ctrllimited="false"/>
    </default>
    <default class="spin">
      <!-- ctrl = Omega_cmd [rad/s] in the rotor joint's sign; kv = I_rotor (exp(h / tau) - 1) / h
           with h = 1 ms and tau = motor_tau_s -->
      <velocity kv="2.2763e-3" ctrllimited="false"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <body name="base" pos="0 0 0.6" quat="0 1 0 0">
      <site name="pivot" pos="0 0 0" size="0.005"/>

      <!-- Gimbal rings: explicit, light inertia (an assumption; the paper gives none).
           The ideal variant makes them massless. -->
      <body name="yaw_ring">
        <joint name="yaw" class="gimbal" axis="0 0 1" limited="false" frictionloss="8.304e-4"/>
        <inertial pos="0 0 0" mass="0.1" diaginertia="3e-4 3e-4 4e-4"/>

        <body name="pitch_ring">
          <!-- stops: rig-data/README.md, pitch -57 / +45 deg -->
          <joint name="pitch" class="gimbal" axis="0 1 0" range="-0.9948377 0.7853982"
                 frictionloss="2.1072e-4"/>
          <inertial pos="0 0 0" mass="0.1" diaginertia="2e-4 3e-4 2e-4"/>

          <body name="quad">
            <!-- stops: rig-data/README.md, roll -37 / +43 deg -->
            <joint name="roll" class="gimbal" axis="1 0 0" range="-0.6457718 0.7504916"
                   frictionloss="2.4957e-4"/>
            <!-- Table 1: m = 1.074 kg; about the pivot Ixx 0.02839, Iyy 0.03066,
                 Izz 0.0439, Ixz 6.87e-7 kg m^2 (tensor entry -Ixz).  The CG is 2 cm above
                 the pivot (rig-data/README.md, h_cg = 0.02 m; z_B is down).  The values
                 below are about the CG, with the four rotor discs' own inertia
                 4 x (I_r/2, I_r/2, I_r) taken out, so that the moving body with its
                 rotors has exactly Table 1's inertia about the pivot:
                   Ixx = 0.02839 - 2 I_r - m h^2 = 0.027871604
                   Iyy = 0.03066 - 2 I_r - m h^2 = 0.030141604
                   Izz = 0.0439  - 4 I_r         = 0.043722408          -->
            <inertial pos="0 0 -0.02" mass="1.074"
                      fullinertia="0.027871604 0.030141604 0.043722408 0 -6.87e-7 0"/>
            <site name="imu" pos="0 0 -0.03" size="0.01"/>
            <!-- the body axes at the pivot: where the body dampers act -->
            <site name="body_axes" pos="0 0 0" size="0.005"/>

            <!-- Rotors at d_cg = 0.2 m (Table 1): 1 front (+x), 2 left (-y), 3 rear (-x),
                 4 right (+y), 3 cm above the arm plane.  1 and 3 turn CCW seen from above
                 (spin vector up, -z_B), 2 and 4 CW (spin vector down, +z_B).
                 Rotor bodies: I_rotor = 4.4398e-5 kg m^2 about the spin axis (Table 1),
                 a thin disc transversally; their mass (1e-7 kg) is negligible, the
                 propellers' mass is in the frame's. -->
            <site name="rotor1" pos="0.2 0 -0.03" size="0.01"/>
            <site name="rotor2" pos="0 -0.2 -0.03" size="0.01"/>
            <site name="rotor3" pos="-0.2 0 -0.03" size="0.01"/>
            <site name="rotor4" pos="0 0.2 -0.03" size="0.01"/>
            <body name="rotor1" pos="0.2 0 -0.03" quat="0 1 0 0">
              <joint name="rotor1" class="rotor"/>
              <inertial pos="0 0 0" mass="1e-7" diaginertia="2.2199e-5 2.2199e-5 4.4398e-5"/>
            </body>
            <body name="rotor2" pos="0 -0.2 -0.03">
              <joint name="rotor2" class="rotor"/>
              <inertial pos="0 0 0" mass="1e-7" diaginertia="2.2199e-5 2.2199e-5 4.4398e-5"/>
            </body>
            <body name="rotor3" pos="-0.2 0 -0.03" quat="0 1 0 0">
              <joint name="rotor3" class="rotor"/>
              <inertial pos="0 0 0" mass="1e-7" diaginertia="2.2199e-5 2.2199e-5 4.4398e-5"/>
            </body>
            <body name="rotor4" pos="0 0.2 -0.03">
              <joint name="rotor4" class="rotor"/>
              <inertial pos="0 0 0" mass="1e-7" diaginertia="2.2199e-5 2.2199e-5 4.4398e-5"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- thrust: a force along -z_B (up) at each rotor -->
    <general name="thrust1" class="thrust" site="rotor1" gear="0 0 -1 0 0 0"/>
    <general name="thrust2" class="thrust" site="rotor2" gear="0 0 -1 0 0 0"/>
    <general name="thrust3" class="thrust" site="rotor3" gear="0 0 -1 0 0 0"/>
    <general name="thrust4" class="thrust" site="rotor4" gear="0 0 -1 0 0 0"/>
    <!-- drag: a torque about z_B, + for the CCW rotors 1, 3, - for the CW rotors 2, 4 -->
    <general name="drag1" class="drag" site="rotor1" gear="0 0 0 0 0 1"/>
    <general name="drag2" class="drag" site="rotor2" gear="0 0 0 0 0 -1"/>
    <general name="drag3" class="drag" site="rotor3" gear="0 0 0 0 0 1"/>
    <general name="drag4" class="drag" site="rotor4" gear="0 0 0 0 0 -1"/>
    <velocity name="spin1" class="spin" joint="rotor1"/>
    <velocity name="spin2" class="spin" joint="rotor2"/>
    <velocity name="spin3" class="spin" joint="rotor3"/>
    <velocity name="spin4" class="spin" joint="rotor4"/>
    <!-- body-axis dampers about x_B, y_B, z_B -->
    <general name="body_damping_x" class="body_damping" site="body_axes" gear="0 0 0 1 0 0"/>
    <general name="body_damping_y" class="body_damping" site="body_axes" gear="0 0 0 0 1 0"/>
    <general name="body_damping_z" class="body_damping" site="body_axes" gear="0 0 0 0 0 1"/>
  </actuator>
</mujoco>
