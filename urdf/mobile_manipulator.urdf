<?xml version="1.0"?>
<!--
  The mobile manipulator of "A Fuzzy Backstepping Control of a Mobile Manipulator with
  Torque Limits Avoidance" (Table 2): a differential-drive platform carrying a two-link
  planar arm that moves in the horizontal plane.

  Modelling choices (the paper leaves them open; see docs/model.md):
  - The platform's planar joint frame (x, y, phi) is on the ground under the midpoint of the
    wheel axle; phi is the heading (the platform's +x axis).
  - b = 0.182 m is HALF the axle track: the right wheel is at -b, the left at +b along the
    platform's left (+y) axis. Both wheels spin about +y, so a positive wheel rate drives
    the platform forward. Wheel radius r = 0.0508 m (the axle is at height r).
  - The chassis' centre of mass lies on the axle midpoint (the paper gives no offset);
    I_c = 0.297 kg m^2 is its yaw inertia. Its roll/pitch inertia does not enter the
    planar dynamics; values of a plausible box are given.
  - I_w = 0.0002 kg m^2 is each wheel's inertia about its axle; about a diameter we take
    a thin disc, M_w r^2 / 4 = 1.0258044e-4 kg m^2 (exact).
  - I_1, I_2 are about each link's centre of mass, vertical axis. The arm's first joint
    is on the chassis centre line, l_a = 0.1 m ahead of the axle midpoint. theta_1 is
    measured from the platform heading, theta_2 from link 1.
  - Effort limits 10 N m on the two wheel joints and the two arm joints.
  - Ground contact (<collision>, used by the ground-force model and the MuJoCo plant; massless,
    so the dynamics do not change): each wheel is a cylinder of the wheel's radius; a massless
    frictionless caster, a sphere of radius 0.025 m at x = +0.20 m ahead of the axle, touches
    the ground, so the chassis rests level on the two wheels and the caster (the arm's mass is
    ahead of the axle); a rear tip-stop, the same sphere at x = -0.20 m, sits 5 mm above the
    ground and only touches it if the platform pitches back by more than 1.4 degrees.
    Friction is not a property of the URDF: tyres get the scenario's ground_friction, the
    caster and the tip-stop none.
-->
<robot name="mobile_manipulator">
  <material name="chassis_blue"><color rgba="0.20 0.35 0.65 1"/></material>
  <material name="wheel_black"><color rgba="0.08 0.08 0.08 1"/></material>
  <material name="link_orange"><color rgba="0.95 0.55 0.10 1"/></material>
  <material name="link_yellow"><color rgba="0.95 0.80 0.15 1"/></material>
  <material name="ee_red"><color rgba="0.85 0.10 0.10 1"/></material>

  <link name="world"/>

  <!-- Planar root: (x, y, phi) of base_footprint in the world plane. -->
  <joint name="platform_joint" type="planar">
    <parent link="world"/>
    <child link="base_footprint"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>

  <link name="base_footprint"/>

  <joint name="base_footprint_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="base_link"/>
    <origin xyz="0 0 0.0508" rpy="0 0 0"/>
  </joint>

  <link name="base_link">
    <inertial>
      <!-- m_c = 17.25 kg on the axle midpoint; I_c = 0.297 kg m^2 about the vertical. -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="17.25"/>
      <inertia ixx="0.15" ixy="0" ixz="0" iyy="0.20" iyz="0" izz="0.297"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.46 0.30 0.12"/></geometry>
      <material name="chassis_blue"/>
    </visual>
  </link>

  <joint name="right_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="right_wheel"/>
    <origin xyz="0 -0.182 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="10" velocity="40"/>
  </joint>

  <link name="right_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.159"/>
      <inertia ixx="1.0258044e-4" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="1.0258044e-4"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0508" length="0.025"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0508" length="0.025"/></geometry>
      <material name="wheel_black"/>
    </visual>
    <visual>
      <!-- a spoke, so the wheel's rotation is visible -->
      <origin xyz="0 -0.014 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.004 0.012"/></geometry>
      <material name="link_yellow"/>
    </visual>
  </link>

  <joint name="left_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="left_wheel"/>
    <origin xyz="0 0.182 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="10" velocity="40"/>
  </joint>

  <link name="left_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.159"/>
      <inertia ixx="1.0258044e-4" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="1.0258044e-4"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0508" length="0.025"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0508" length="0.025"/></geometry>
      <material name="wheel_black"/>
    </visual>
    <visual>
      <origin xyz="0 0.014 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.004 0.012"/></geometry>
      <material name="link_yellow"/>
    </visual>
  </link>

  <!-- Front caster (frictionless, massless): touches the ground 0.20 m ahead of the axle. -->
  <joint name="caster_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster"/>
    <origin xyz="0.20 0 -0.0258" rpy="0 0 0"/>
  </joint>
  <link name="caster">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
      <material name="wheel_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
    </collision>
  </link>

  <!-- Rear tip-stop (frictionless, massless): 5 mm above the ground, 0.20 m behind the axle. -->
  <joint name="tip_stop_joint" type="fixed">
    <parent link="base_link"/>
    <child link="tip_stop"/>
    <origin xyz="-0.20 0 -0.0208" rpy="0 0 0"/>
  </joint>
  <link name="tip_stop">
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
    </collision>
  </link>

  <!-- Arm: joint 1 at l_a = 0.1 m ahead of the axle midpoint, on top of the chassis. -->
  <joint name="arm_joint_1" type="continuous">
    <parent link="base_link"/>
    <child link="arm_link_1"/>
    <origin xyz="0.1 0 0.15" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="10" velocity="10"/>
  </joint>

  <link name="arm_link_1">
    <inertial>
      <!-- m_1 = 2.56 kg at l_cm1 = 0.252 m; I_1 = 0.148 kg m^2 about the vertical. -->
      <origin xyz="0.252 0 0" rpy="0 0 0"/>
      <mass value="2.56"/>
      <inertia ixx="0.0007" ixy="0" ixz="0" iyy="0.148" iyz="0" izz="0.148"/>
    </inertial>
    <visual>
      <origin xyz="0.257 0 0" rpy="0 0 0"/>
      <geometry><box size="0.554 0.045 0.035"/></geometry>
      <material name="link_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.05"/></geometry>
      <material name="wheel_black"/>
    </visual>
  </link>

  <joint name="arm_joint_2" type="continuous">
    <parent link="arm_link_1"/>
    <child link="arm_link_2"/>
    <origin xyz="0.514 0 0.04" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="10" velocity="10"/>
  </joint>

  <link name="arm_link_2">
    <inertial>
      <!-- m_2 = 1.07 kg at l_cm2 = 0.243 m; I_2 = 0.0228 kg m^2 about the vertical. -->
      <origin xyz="0.243 0 0" rpy="0 0 0"/>
      <mass value="1.07"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0228" iyz="0" izz="0.0228"/>
    </inertial>
    <visual>
      <origin xyz="0.181 0 0" rpy="0 0 0"/>
      <geometry><box size="0.382 0.035 0.03"/></geometry>
      <material name="link_yellow"/>
    </visual>
    <visual>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.028" length="0.045"/></geometry>
      <material name="wheel_black"/>
    </visual>
  </link>

  <!-- End effector: the tip of link 2 (l_2 = 0.362 m), massless. -->
  <joint name="ee_joint" type="fixed">
    <parent link="arm_link_2"/>
    <child link="ee"/>
    <origin xyz="0.362 0 0" rpy="0 0 0"/>
  </joint>

  <link name="ee">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
      <material name="ee_red"/>
    </visual>
  </link>
</robot>
