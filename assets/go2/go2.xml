<!--
  Unitree Go2, primitive-geometry model for slr_warp (torque-controlled, no actuators).

  Figures (not file text) from the public Go2 descriptions, all BSD-3-Clause, as collected
  in the project's reference notes: Unitree's go2_description URDF (kinematic tree,
  inertials, joint limits, effort/velocity limits), MuJoCo Menagerie unitree_go2 (collision
  primitive sizes, armature), unitree_rl_gym / Isaac Lab configs (friction, foot radius).

  Conventions:
  - Base frame: x forward, y left, z up. Units: m, kg, rad, N m.
  - Tree order FL, FR, RL, RR; each leg hip (axis x), thigh (axis y), calf (axis y).
  - Every body has an explicit <inertial>; the calf inertial includes the foot.
  - The foot is a sphere geom named {leg}_foot on the calf body (no separate foot body),
    so Newton imports exactly 13 bodies and no fixed joints.
  - Robot geoms use contype=0 conaffinity=1: they never collide with each other but do
    collide with terrain geoms that keep MuJoCo's default contype=conaffinity=1.
  - No actuators: joint torques come from an external PD law (Newton control.joint_f).
    actuatorfrcrange records the motor effort limits.
-->
<mujoco model="go2">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005"/>

  <default>
    <!-- armature: ~0.01 kg m^2 (Menagerie); damping: small viscous term, N m s/rad -->
    <joint type="hinge" limited="true" armature="0.01" damping="0.1" frictionloss="0"/>
    <!-- non-foot geoms: mu 0.6; robot geoms collide only with the terrain -->
    <geom contype="0" conaffinity="1" condim="3" friction="0.6 0.005 0.0001"
          rgba="0.2 0.2 0.2 1"/>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0.42">
      <freejoint name="base_free"/>
      <inertial pos="0.021112 0 -0.005366" mass="6.921"
                fullinertia="0.02448 0.098077 0.107 0.00012166 0.0014849 0"/>
      <!-- trunk box (half extents) and head -->
      <geom name="base_box" type="box" size="0.1881 0.04675 0.057"/>
      <geom name="head" type="cylinder" size="0.05 0.045" pos="0.285 0 0.01"/>

      <!-- ===================== front left ===================== -->
      <body name="FL_hip" pos="0.1934 0.0465 0">
        <inertial pos="-0.0054 0.00194 -0.000105" mass="0.678" diaginertia="0.00048 0.000884 0.000596"/>
        <joint name="FL_hip_joint" axis="1 0 0" range="-1.0472 1.0472" actuatorfrcrange="-23.7 23.7"/>
        <geom name="FL_hip_cyl" type="cylinder" size="0.046 0.02" pos="0 0.08 0" quat="0.707107 0.707107 0 0"/>
        <body name="FL_thigh" pos="0 0.0955 0">
          <inertial pos="-0.00374 -0.0223 -0.0327" mass="1.152" diaginertia="0.00584 0.0058 0.00103"/>
          <joint name="FL_thigh_joint" axis="0 1 0" range="-1.5708 3.4907" actuatorfrcrange="-23.7 23.7"/>
          <geom name="FL_thigh_box" type="box" size="0.017 0.01225 0.1065" pos="0 0 -0.1065"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.0063 -0.0006 -0.1414" mass="0.241" diaginertia="0.00149 0.00146 0.000053"/>
            <joint name="FL_calf_joint" axis="0 1 0" range="-2.7227 -0.83776" actuatorfrcrange="-45.43 45.43"/>
            <geom name="FL_calf_cap" type="capsule" size="0.012" fromto="0.008 0 -0.02 0 0 -0.18"/>
            <geom name="FL_foot" type="sphere" size="0.022" pos="-0.002 0 -0.213" friction="0.8 0.005 0.0001"/>
          </body>
        </body>
      </body>

      <!-- ===================== front right ===================== -->
      <body name="FR_hip" pos="0.1934 -0.0465 0">
        <inertial pos="-0.0054 -0.00194 -0.000105" mass="0.678" diaginertia="0.00048 0.000884 0.000596"/>
        <joint name="FR_hip_joint" axis="1 0 0" range="-1.0472 1.0472" actuatorfrcrange="-23.7 23.7"/>
        <geom name="FR_hip_cyl" type="cylinder" size="0.046 0.02" pos="0 -0.08 0" quat="0.707107 0.707107 0 0"/>
        <body name="FR_thigh" pos="0 -0.0955 0">
          <inertial pos="-0.00374 0.0223 -0.0327" mass="1.152" diaginertia="0.00584 0.0058 0.00103"/>
          <joint name="FR_thigh_joint" axis="0 1 0" range="-1.5708 3.4907" actuatorfrcrange="-23.7 23.7"/>
          <geom name="FR_thigh_box" type="box" size="0.017 0.01225 0.1065" pos="0 0 -0.1065"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.0063 0.0006 -0.1414" mass="0.241" diaginertia="0.00149 0.00146 0.000053"/>
            <joint name="FR_calf_joint" axis="0 1 0" range="-2.7227 -0.83776" actuatorfrcrange="-45.43 45.43"/>
            <geom name="FR_calf_cap" type="capsule" size="0.012" fromto="0.008 0 -0.02 0 0 -0.18"/>
            <geom name="FR_foot" type="sphere" size="0.022" pos="-0.002 0 -0.213" friction="0.8 0.005 0.0001"/>
          </body>
        </body>
      </body>

      <!-- ===================== rear left ===================== -->
      <body name="RL_hip" pos="-0.1934 0.0465 0">
        <inertial pos="0.0054 0.00194 -0.000105" mass="0.678" diaginertia="0.00048 0.000884 0.000596"/>
        <joint name="RL_hip_joint" axis="1 0 0" range="-1.0472 1.0472" actuatorfrcrange="-23.7 23.7"/>
        <geom name="RL_hip_cyl" type="cylinder" size="0.046 0.02" pos="0 0.08 0" quat="0.707107 0.707107 0 0"/>
        <body name="RL_thigh" pos="0 0.0955 0">
          <inertial pos="-0.00374 -0.0223 -0.0327" mass="1.152" diaginertia="0.00584 0.0058 0.00103"/>
          <joint name="RL_thigh_joint" axis="0 1 0" range="-0.5236 4.5379" actuatorfrcrange="-23.7 23.7"/>
          <geom name="RL_thigh_box" type="box" size="0.017 0.01225 0.1065" pos="0 0 -0.1065"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.0063 -0.0006 -0.1414" mass="0.241" diaginertia="0.00149 0.00146 0.000053"/>
            <joint name="RL_calf_joint" axis="0 1 0" range="-2.7227 -0.83776" actuatorfrcrange="-45.43 45.43"/>
            <geom name="RL_calf_cap" type="capsule" size="0.012" fromto="0.008 0 -0.02 0 0 -0.18"/>
            <geom name="RL_foot" type="sphere" size="0.022" pos="-0.002 0 -0.213" friction="0.8 0.005 0.0001"/>
          </body>
        </body>
      </body>

      <!-- ===================== rear right ===================== -->
      <body name="RR_hip" pos="-0.1934 -0.0465 0">
        <inertial pos="0.0054 -0.00194 -0.000105" mass="0.678" diaginertia="0.00048 0.000884 0.000596"/>
        <joint name="RR_hip_joint" axis="1 0 0" range="-1.0472 1.0472" actuatorfrcrange="-23.7 23.7"/>
        <geom name="RR_hip_cyl" type="cylinder" size="0.046 0.02" pos="0 -0.08 0" quat="0.707107 0.707107 0 0"/>
        <body name="RR_thigh" pos="0 -0.0955 0">
          <inertial pos="-0.00374 0.0223 -0.0327" mass="1.152" diaginertia="0.00584 0.0058 0.00103"/>
          <joint name="RR_thigh_joint" axis="0 1 0" range="-0.5236 4.5379" actuatorfrcrange="-23.7 23.7"/>
          <geom name="RR_thigh_box" type="box" size="0.017 0.01225 0.1065" pos="0 0 -0.1065"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.0063 0.0006 -0.1414" mass="0.241" diaginertia="0.00149 0.00146 0.000053"/>
            <joint name="RR_calf_joint" axis="0 1 0" range="-2.7227 -0.83776" actuatorfrcrange="-45.43 45.43"/>
            <geom name="RR_calf_cap" type="capsule" size="0.012" fromto="0.008 0 -0.02 0 0 -0.18"/>
            <geom name="RR_foot" type="sphere" size="0.022" pos="-0.002 0 -0.213" friction="0.8 0.005 0.0001"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
