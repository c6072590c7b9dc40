<?xml version="1.0"?>
<!-- PR2 without meshes, written from shared/reference/pr2-kinematics.md (numbers from ROS
     pr2_description, BSD licence). No base joints: a vkctask spec adds the planar base.
     Arm velocity limits are 0.6 x the tested values, as in pr2_description.
     Inertials (for the mujoco engine only; kinematics ignore them) are approximate values after
     pr2_description with diagonal tensors; links this model leaves out (upper arm, forearm,
     gripper palm and fingers) are lumped into the roll link that carries them. -->
<robot name="pr2">
  <!-- Visual geometry: simple primitives for the 3D scene (sizes approximate); they do not change the kinematics. -->
  <material name="grey"><color rgba="0.75 0.76 0.8 1"/></material>
  <material name="dark"><color rgba="0.3 0.3 0.35 1"/></material>
  <material name="blue"><color rgba="0.35 0.5 0.8 1"/></material>
  <link name="base_footprint"/>
  <link name="base_link">
    <inertial><origin xyz="-0.061 0 0.1465" rpy="0 0 0"/><mass value="116.0"/><inertia ixx="5.652" ixy="0" ixz="0" iyy="5.669" iyz="0" izz="3.683"/></inertial>
    <visual>
      <origin xyz="0 0 0.09" rpy="0 0 0"/>
      <geometry><box size="0.65 0.65 0.23"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="-0.1 0 0.5" rpy="0 0 0"/>
      <geometry><box size="0.2 0.3 0.6"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="torso_lift_link">
    <inertial><origin xyz="-0.1 0 -0.0885" rpy="0 0 0"/><mass value="36.248"/><inertia ixx="2.772" ixy="0" ixz="0" iyy="2.51" iyz="0" izz="0.526"/></inertial>
    <visual>
      <origin xyz="-0.05 0 -0.1" rpy="0 0 0"/>
      <geometry><box size="0.3 0.26 0.5"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.38" rpy="0 0 0"/>
      <geometry><box size="0.15 0.3 0.15"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <link name="r_shoulder_pan_link">
    <inertial><origin xyz="-0.0012 0.0245 -0.0982" rpy="0 0 0"/><mass value="25.799"/><inertia ixx="0.866" ixy="0" ixz="0" iyy="0.874" iyz="0" izz="0.273"/></inertial>
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.3"/></geometry>
      <material name="blue"/>
    </visual>
  </link>
  <link name="r_shoulder_lift_link">
    <inertial><origin xyz="0.0220 -0.0266 -0.0313" rpy="0 0 0"/><mass value="2.75"/><inertia ixx="0.021" ixy="0" ixz="0" iyy="0.0212" iyz="0" izz="0.0197"/></inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.075"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="r_upper_arm_roll_link">
    <inertial><origin xyz="0.210 -0.016 0" rpy="0 0 0"/><mass value="6.118"/><inertia ixx="0.016" ixy="0" ixz="0" iyy="0.087" iyz="0" izz="0.087"/></inertial>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.055" length="0.34"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="r_elbow_flex_link">
    <inertial><origin xyz="0.0101 0.0003 -0.0121" rpy="0 0 0"/><mass value="1.903"/><inertia ixx="0.00346" ixy="0" ixz="0" iyy="0.00441" iyz="0" izz="0.00359"/></inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <link name="r_forearm_roll_link">
    <inertial><origin xyz="0.181 0 -0.009" rpy="0 0 0"/><mass value="2.68"/><inertia ixx="0.0037" ixy="0" ixz="0" iyy="0.015" iyz="0" izz="0.0166"/></inertial>
    <visual>
      <origin xyz="0.16 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.045" length="0.28"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="r_wrist_flex_link">
    <inertial><origin xyz="-0.0016 0 -0.0008" rpy="0 0 0"/><mass value="0.614"/><inertia ixx="0.00065" ixy="0" ixz="0" iyy="0.00065" iyz="0" izz="0.0002"/></inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <link name="r_wrist_roll_link">
    <inertial><origin xyz="0.07 0 0" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0015" iyz="0" izz="0.0016"/></inertial>
    <visual>
      <origin xyz="0.06 0 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.09 0.05"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="0.145 0.025 0" rpy="0 0 0"/>
      <geometry><box size="0.07 0.012 0.025"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0.145 -0.025 0" rpy="0 0 0"/>
      <geometry><box size="0.07 0.012 0.025"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="r_gripper_tool_frame"/>
  <link name="l_shoulder_pan_link">
    <inertial><origin xyz="-0.0012 -0.0245 -0.0982" rpy="0 0 0"/><mass value="25.799"/><inertia ixx="0.866" ixy="0" ixz="0" iyy="0.874" iyz="0" izz="0.273"/></inertial>
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.3"/></geometry>
      <material name="blue"/>
    </visual>
  </link>
  <link name="l_shoulder_lift_link">
    <inertial><origin xyz="0.0220 0.0266 -0.0313" rpy="0 0 0"/><mass value="2.75"/><inertia ixx="0.021" ixy="0" ixz="0" iyy="0.0212" iyz="0" izz="0.0197"/></inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.075"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="l_upper_arm_roll_link">
    <inertial><origin xyz="0.210 0.016 0" rpy="0 0 0"/><mass value="6.118"/><inertia ixx="0.016" ixy="0" ixz="0" iyy="0.087" iyz="0" izz="0.087"/></inertial>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.055" length="0.34"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="l_elbow_flex_link">
    <inertial><origin xyz="0.0101 0.0003 -0.0121" rpy="0 0 0"/><mass value="1.903"/><inertia ixx="0.00346" ixy="0" ixz="0" iyy="0.00441" iyz="0" izz="0.00359"/></inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <link name="l_forearm_roll_link">
    <inertial><origin xyz="0.181 0 -0.009" rpy="0 0 0"/><mass value="2.68"/><inertia ixx="0.0037" ixy="0" ixz="0" iyy="0.015" iyz="0" izz="0.0166"/></inertial>
    <visual>
      <origin xyz="0.16 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.045" length="0.28"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="l_wrist_flex_link">
    <inertial><origin xyz="-0.0016 0 -0.0008" rpy="0 0 0"/><mass value="0.614"/><inertia ixx="0.00065" ixy="0" ixz="0" iyy="0.00065" iyz="0" izz="0.0002"/></inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <link name="l_wrist_roll_link">
    <inertial><origin xyz="0.07 0 0" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0015" iyz="0" izz="0.0016"/></inertial>
    <visual>
      <origin xyz="0.06 0 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.09 0.05"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="0.145 0.025 0" rpy="0 0 0"/>
      <geometry><box size="0.07 0.012 0.025"/></geometry>
      <material name="grey"/>
    </visual>
    <visual>
      <origin xyz="0.145 -0.025 0" rpy="0 0 0"/>
      <geometry><box size="0.07 0.012 0.025"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="l_gripper_tool_frame"/>
  <joint name="base_footprint_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="base_link"/>
    <origin xyz="0 0 0.051" rpy="0 0 0"/>
  </joint>
  <joint name="torso_lift_joint" type="prismatic">
    <parent link="base_link"/>
    <child link="torso_lift_link"/>
    <origin xyz="-0.05 0 0.739675" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0000" upper="0.3300" effort="10000" velocity="0.013"/>
  </joint>
  <joint name="r_shoulder_pan_joint" type="revolute">
    <parent link="torso_lift_link"/>
    <child link="r_shoulder_pan_link"/>
    <origin xyz="0 -0.188 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.2854" upper="0.7146" effort="30" velocity="2.088"/>
  </joint>
  <joint name="r_shoulder_lift_joint" type="revolute">
    <parent link="r_shoulder_pan_link"/>
    <child link="r_shoulder_lift_link"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5236" upper="1.3963" effort="30" velocity="2.082"/>
  </joint>
  <joint name="r_upper_arm_roll_joint" type="revolute">
    <parent link="r_shoulder_lift_link"/>
    <child link="r_upper_arm_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.9000" upper="0.8000" effort="30" velocity="3.27"/>
  </joint>
  <joint name="r_elbow_flex_joint" type="revolute">
    <parent link="r_upper_arm_roll_link"/>
    <child link="r_elbow_flex_link"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3213" upper="0.0000" effort="30" velocity="3.3"/>
  </joint>
  <joint name="r_forearm_roll_joint" type="continuous">
    <parent link="r_elbow_flex_link"/>
    <child link="r_forearm_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" velocity="3.6"/>
  </joint>
  <joint name="r_wrist_flex_joint" type="revolute">
    <parent link="r_forearm_roll_link"/>
    <child link="r_wrist_flex_link"/>
    <origin xyz="0.321 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.1800" upper="0.0000" effort="30" velocity="3.078"/>
  </joint>
  <joint name="r_wrist_roll_joint" type="continuous">
    <parent link="r_wrist_flex_link"/>
    <child link="r_wrist_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" velocity="3.6"/>
  </joint>
  <joint name="r_gripper_tool_joint" type="fixed">
    <parent link="r_wrist_roll_link"/>
    <child link="r_gripper_tool_frame"/>
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="l_shoulder_pan_joint" type="revolute">
    <parent link="torso_lift_link"/>
    <child link="l_shoulder_pan_link"/>
    <origin xyz="0 0.188 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.7146" upper="2.2854" effort="30" velocity="2.088"/>
  </joint>
  <joint name="l_shoulder_lift_joint" type="revolute">
    <parent link="l_shoulder_pan_link"/>
    <child link="l_shoulder_lift_link"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5236" upper="1.3963" effort="30" velocity="2.082"/>
  </joint>
  <joint name="l_upper_arm_roll_joint" type="revolute">
    <parent link="l_shoulder_lift_link"/>
    <child link="l_upper_arm_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.8000" upper="3.9000" effort="30" velocity="3.27"/>
  </joint>
  <joint name="l_elbow_flex_joint" type="revolute">
    <parent link="l_upper_arm_roll_link"/>
    <child link="l_elbow_flex_link"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3213" upper="0.0000" effort="30" velocity="3.3"/>
  </joint>
  <joint name="l_forearm_roll_joint" type="continuous">
    <parent link="l_elbow_flex_link"/>
    <child link="l_forearm_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" velocity="3.6"/>
  </joint>
  <joint name="l_wrist_flex_joint" type="revolute">
    <parent link="l_forearm_roll_link"/>
    <child link="l_wrist_flex_link"/>
    <origin xyz="0.321 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.1800" upper="0.0000" effort="30" velocity="3.078"/>
  </joint>
  <joint name="l_wrist_roll_joint" type="continuous">
    <parent link="l_wrist_flex_link"/>
    <child link="l_wrist_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" velocity="3.6"/>
  </joint>
  <joint name="l_gripper_tool_joint" type="fixed">
    <parent link="l_wrist_roll_link"/>
    <child link="l_gripper_tool_frame"/>
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
  </joint>
</robot>
