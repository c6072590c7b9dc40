<?xml version="1.0"?>
<!-- twoarm: a small dual-arm robot for fast tests and for proving nothing in vkctask
     is PR2-specific. A revolute torso joint belongs to the common chain; each arm has a revolute,
     a prismatic and a continuous joint; a mimic finger hangs off each tool frame.
     The inertials are made-up plausible values (for the mujoco engine; kinematics ignore them). -->
<robot name="twoarm">
  <!-- Visual geometry: simple primitives for the 3D scene; they do not change the kinematics. -->
  <material name="grey"><color rgba="0.75 0.76 0.8 1"/></material>
  <material name="dark"><color rgba="0.3 0.3 0.35 1"/></material>
  <material name="blue"><color rgba="0.35 0.5 0.8 1"/></material>
  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.4 0.4 0.1"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.4"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="torso_link">
    <inertial><origin xyz="0 0 0.05" rpy="0 0 0"/><mass value="5.0"/><inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/></inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.15 0.5 0.2"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="right_shoulder_yaw_link">
    <inertial><origin xyz="0.025 0 0" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.08"/></geometry>
      <material name="blue"/>
    </visual>
  </link>
  <link name="right_shoulder_pitch_link">
    <inertial><origin xyz="0.15 0 0" rpy="0 0 0"/><mass value="1.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.012"/></inertial>
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.03" length="0.3"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="right_elbow_slide_link">
    <inertial><origin xyz="0.12 0 0" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.006"/></inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.025" length="0.25"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <link name="right_wrist_roll_link">
    <inertial><origin xyz="0.05 0 0" rpy="0 0 0"/><mass value="0.3"/><inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/></inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.05 0.04"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="right_tool"/>
  <link name="right_finger">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.05"/><inertia ixx="1e-05" ixy="0" ixz="0" iyy="1e-05" iyz="0" izz="1e-05"/></inertial>
    <visual>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.01 0.02"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <link name="left_shoulder_yaw_link">
    <inertial><origin xyz="0.025 0 0" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.08"/></geometry>
      <material name="blue"/>
    </visual>
  </link>
  <link name="left_shoulder_pitch_link">
    <inertial><origin xyz="0.15 0 0" rpy="0 0 0"/><mass value="1.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.012"/></inertial>
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.03" length="0.3"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="left_elbow_slide_link">
    <inertial><origin xyz="0.12 0 0" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.006" iyz="0" izz="0.006"/></inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.025" length="0.25"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <link name="left_wrist_roll_link">
    <inertial><origin xyz="0.05 0 0" rpy="0 0 0"/><mass value="0.3"/><inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/></inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.05 0.04"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="left_tool"/>
  <link name="left_finger">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.05"/><inertia ixx="1e-05" ixy="0" ixz="0" iyy="1e-05" iyz="0" izz="1e-05"/></inertial>
    <visual>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.01 0.02"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <joint name="torso_yaw_joint" type="revolute">
    <parent link="base_link"/>
    <child link="torso_link"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0000" upper="2.0000" effort="100.0" velocity="1.0"/>
  </joint>
  <joint name="right_shoulder_yaw_joint" type="revolute">
    <parent link="torso_link"/>
    <child link="right_shoulder_yaw_link"/>
    <origin xyz="0 -0.25 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5000" upper="2.5000" effort="10" velocity="2.0"/>
  </joint>
  <joint name="right_shoulder_pitch_joint" type="revolute">
    <parent link="right_shoulder_yaw_link"/>
    <child link="right_shoulder_pitch_link"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5000" upper="1.5000" effort="10" velocity="2.0"/>
  </joint>
  <joint name="right_elbow_slide_joint" type="prismatic">
    <parent link="right_shoulder_pitch_link"/>
    <child link="right_elbow_slide_link"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.0500" upper="0.1500" effort="10" velocity="0.5"/>
  </joint>
  <joint name="right_wrist_roll_joint" type="continuous">
    <parent link="right_elbow_slide_link"/>
    <child link="right_wrist_roll_link"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="10" velocity="3.0"/>
  </joint>
  <joint name="right_tool_joint" type="fixed">
    <parent link="right_wrist_roll_link"/>
    <child link="right_tool"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="right_finger_joint" type="prismatic">
    <parent link="right_tool"/>
    <child link="right_finger"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.0200" upper="0.0200" effort="100.0" velocity="0.1"/>
    <mimic joint="right_wrist_roll_joint" multiplier="0.01" offset="0.0"/>
  </joint>
  <joint name="left_shoulder_yaw_joint" type="revolute">
    <parent link="torso_link"/>
    <child link="left_shoulder_yaw_link"/>
    <origin xyz="0 0.25 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5000" upper="2.5000" effort="10" velocity="2.0"/>
  </joint>
  <joint name="left_shoulder_pitch_joint" type="revolute">
    <parent link="left_shoulder_yaw_link"/>
    <child link="left_shoulder_pitch_link"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5000" upper="1.5000" effort="10" velocity="2.0"/>
  </joint>
  <joint name="left_elbow_slide_joint" type="prismatic">
    <parent link="left_shoulder_pitch_link"/>
    <child link="left_elbow_slide_link"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.0500" upper="0.1500" effort="10" velocity="0.5"/>
  </joint>
  <joint name="left_wrist_roll_joint" type="continuous">
    <parent link="left_elbow_slide_link"/>
    <child link="left_wrist_roll_link"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="10" velocity="3.0"/>
  </joint>
  <joint name="left_tool_joint" type="fixed">
    <parent link="left_wrist_roll_link"/>
    <child link="left_tool"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="left_finger_joint" type="prismatic">
    <parent link="left_tool"/>
    <child link="left_finger"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.0200" upper="0.0200" effort="100.0" velocity="0.1"/>
    <mimic joint="left_wrist_roll_joint" multiplier="0.01" offset="0.0"/>
  </joint>
</robot>
