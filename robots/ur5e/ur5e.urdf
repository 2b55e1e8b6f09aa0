<?xml version="1.0"?>
<!-- UR5e kinematics for qpstack: the fixed base, the six revolute joints and the flange frame tool0.
     Written for qpstack from Universal Robots' published numbers; no other robot description was used.

     Where each number comes from:
     - Geometry: Universal Robots, "Parameters for calculations of kinematics and dynamics" (support
       FAQ 45257, valid for e-Series software 5.1.0), UR5e Denavit-Hartenberg table:
         joint  a [m]     d [m]    alpha [rad]
           1    0         0.1625    pi/2
           2   -0.425     0         0
           3   -0.3922    0         0
           4    0         0.1333    pi/2
           5    0         0.0997   -pi/2
           6    0         0.0996    0
       and theta = q (no joint offsets).
     - Position limits: UR5e User Manual (e-Series), technical specifications, "Working range"
       ±360° for every joint, i.e. ±2π = ±6.283185307179586 rad.
     - Speed limits: UR5e User Manual (e-Series), technical specifications, 180°/s for base,
       shoulder, elbow, wrist 1, wrist 2 and wrist 3, i.e. π = 3.141592653589793 rad/s.
     - Effort limits: Universal Robots support article "Max. joint torques": the UR5e has size-3
       joints (150 N·m) at base, shoulder and elbow and size-1 joints (28 N·m) at the three wrists.

     Construction: the DH transform of joint i is Rot_z(q_i)·Trans_z(d_i)·Trans_x(a_i)·Rot_x(alpha_i).
     Each URDF joint turns about its own z axis; the constant part Trans_z(d)·Trans_x(a)·Rot_x(alpha)
     of joint i is the origin of joint i+1 (xyz = (a, 0, d), rpy = (alpha, 0, 0)), and that of
     joint 6 is the origin of the fixed tool0 joint. So base_link is the DH base frame (the frame
     the UR controller calls Base) and tool0 is the DH frame 6 (the tool flange, the TCP with a
     zero offset), for every q.

     No <safety_controller>: Universal Robots publishes no soft limits, so the soft limits are the
     hard ones. No meshes or transmissions.

     Dynamics (each moving link's inertial element), for a physics engine; the kinematics do not
     read them:
     - Published: the masses and centres of mass of the same FAQ 45257 table, UR5e,
         link  mass [kg]  centre of mass in DH frame i [m]
           1    3.761     (0, -0.02561,  0.00193)
           2    8.058     (0.2125, 0,    0.11336)
           3    2.846     (0.15,   0,    0.0265)
           4    1.37      (0, -0.0018,   0.01634)
           5    1.3       (0,  0.0018,   0.01634)
           6    0.365     (0,  0,       -0.001159)
       moved into each URDF link's frame: DH frame i is link i's frame times the origin of the
       joint after it, so c_urdf = (a_i, 0, d_i) + Rot_x(alpha_i) c_dh (wrist_3_link: tool0's origin).
     - Modelled: the inertia tensors. Universal Robots publishes none for the UR5e (the FAQ calls
       them negligible at its size). Each link is a uniform solid cylinder about its centre of mass,
       along the link's long axis (x for the upper arm and forearm, z for the others), of the radius
       r and length L written at the link: I_axis = m r^2 / 2, I_perp = m (3 r^2 + L^2) / 12. -->
<robot name="ur5e">
  <link name="base_link"/>
  <link name="shoulder_link">
    <!-- 3.761 kg at UR's centre of mass; a solid cylinder along z, r = 0.06 m, L = 0.15 m -->
    <inertial>
      <origin xyz="0 -0.00193 0.13689" rpy="0 0 0"/>
      <mass value="3.761"/>
      <inertia ixx="0.010436775" ixy="0" ixz="0" iyy="0.010436775" iyz="0" izz="0.0067698"/>
    </inertial>
  </link>
  <link name="upper_arm_link">
    <!-- 8.058 kg at UR's centre of mass; a solid cylinder along x, r = 0.054 m, L = 0.425 m -->
    <inertial>
      <origin xyz="-0.2125 0 0.11336" rpy="0 0 0"/>
      <mass value="8.058"/>
      <inertia ixx="0.011748564" ixy="0" ixz="0" iyy="0.12716397" iyz="0" izz="0.12716397"/>
    </inertial>
  </link>
  <link name="forearm_link">
    <!-- 2.846 kg at UR's centre of mass; a solid cylinder along x, r = 0.04 m, L = 0.3922 m -->
    <inertial>
      <origin xyz="-0.2422 0 0.0265" rpy="0 0 0"/>
      <mass value="2.846"/>
      <inertia ixx="0.0022768" ixy="0" ixz="0" iyy="0.0376195759" iyz="0" izz="0.0376195759"/>
    </inertial>
  </link>
  <link name="wrist_1_link">
    <!-- 1.37 kg at UR's centre of mass; a solid cylinder along z, r = 0.04 m, L = 0.12 m -->
    <inertial>
      <origin xyz="0 -0.01634 0.1315" rpy="0 0 0"/>
      <mass value="1.37"/>
      <inertia ixx="0.002192" ixy="0" ixz="0" iyy="0.002192" iyz="0" izz="0.001096"/>
    </inertial>
  </link>
  <link name="wrist_2_link">
    <!-- 1.3 kg at UR's centre of mass; a solid cylinder along z, r = 0.04 m, L = 0.12 m -->
    <inertial>
      <origin xyz="0 0.01634 0.0979" rpy="0 0 0"/>
      <mass value="1.3"/>
      <inertia ixx="0.00208" ixy="0" ixz="0" iyy="0.00208" iyz="0" izz="0.00104"/>
    </inertial>
  </link>
  <link name="wrist_3_link">
    <!-- 0.365 kg at UR's centre of mass; a solid cylinder along z, r = 0.04 m, L = 0.04 m -->
    <inertial>
      <origin xyz="0 0 0.098441" rpy="0 0 0"/>
      <mass value="0.365"/>
      <inertia ixx="0.000194666667" ixy="0" ixz="0" iyy="0.000194666667" iyz="0" izz="0.000292"/>
    </inertial>
  </link>
  <link name="tool0"/>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <!-- DH joint 1: d1 = 0.1625, a1 = 0, alpha1 = pi/2 -->
    <origin xyz="0 0 0.1625" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <!-- DH joint 2: d2 = 0, a2 = -0.425, alpha2 = 0 -->
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <!-- DH joint 3: d3 = 0, a3 = -0.3922, alpha3 = 0 -->
    <origin xyz="-0.3922 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <!-- DH joint 4: d4 = 0.1333, a4 = 0, alpha4 = pi/2 -->
    <origin xyz="0 0 0.1333" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <!-- DH joint 5: d5 = 0.0997, a5 = 0, alpha5 = -pi/2 -->
    <origin xyz="0 0 0.0997" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="tool0_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <!-- DH joint 6: d6 = 0.0996, a6 = 0, alpha6 = 0 -->
    <origin xyz="0 0 0.0996" rpy="0 0 0"/>
  </joint>
</robot>
