# yaml-language-server: $schema=../docs/spec.schema.json
# The small robot: no planar base, the common chain is the URDF joint torso_yaw_joint. Each arm
# has 4 DOF (revolute, revolute, prismatic, continuous), fewer than the 6 of the VKC, so the
# coordination constraint (8) cannot hold exactly and gets a slack.
version: 1
name: twoarm_vkc
description: twoarm, VKC method (3 prismatic + spherical), torso yaw as the common chain

robot:
  urdf: ../robots/twoarm/twoarm.urdf
  common_joints: [torso_yaw_joint]   # checked against the path base_link → torso_link
  torso: torso_link
  arms:
    - {name: right, tip: right_tool}
    - {name: left, tip: left_tool}
  initial:
    right_shoulder_yaw_joint: 0.3
    right_shoulder_pitch_joint: 0.4
    right_elbow_slide_joint: 0.05
    left_shoulder_yaw_joint: -0.3
    left_shoulder_pitch_joint: 0.4
    left_elbow_slide_joint: 0.05

vkc:
  parent: torso_link
  joints:
    - {name: vkc_x, type: prismatic, axis: [1, 0, 0]}
    - {name: vkc_y, type: prismatic, axis: [0, 1, 0]}
    - {name: vkc_z, type: prismatic, axis: [0, 0, 1]}
    - {name: vkc_ball, type: spherical}
  anchor: midpoint

controller:
  method: vkc
  rate_hz: 200
  stages:
    - name: qp1                   # over (q̇s, χ̇): torso yaw and the VKC
      objectives:
        - {type: velocity_norm, weight: 1.0}
        - {type: manipulability, chain: extended, weight: 0.01}
      constraints:
        - {type: admittance, damping: [20, 20, 20, 5, 5, 5], slack_weight: 1000}
        - {type: joint_limits, gain: 1.0, margin: 0.05}
        - {type: velocity_limits}
    - name: qp2                   # over (q̇1, q̇2)
      objectives:
        - {type: velocity_norm, weight: 1.0}
        - {type: manipulability, chain: right, weight: 0.01}
        - {type: manipulability, chain: left, weight: 0.01}
      constraints:
        - {type: coordination, gain: 1.0, slack_weight: 100}   # 4-DOF arms: must have a slack
        - {type: closed_loop, gain: 1.0, slack_weight: 1000}
        - {type: joint_limits, gain: 1.0, margin: 0.01}
        - {type: velocity_limits}

simulation:
  duration: 5.0
  wrench:
    type: sine
    amplitude: [0.5, 0.5, 0.5, 0, 0, 0.2]
    frequency: [0.5, 0.5, 0.5, 0, 0, 0.5]

baseline:                         # pytest --vkc-update-baselines rewrites it and prints what changed
  file: baselines/twoarm_vkc.json
  trajectories: true
