# yaml-language-server: $schema=../docs/spec.schema.json
# Three stages with real priority (method vkc_refine): Algorithm 1's two stages, then a third
# over the arms (q̇1, q̇2) for secondary tasks, under freeze rows that keep stage 2's task values
# (the arms' coordination with the VKC (8) and the closed loop (2)–(3)) exactly as stage 2
# achieved them. The third stage swings the right elbow away from the torso (link_distance) and
# raises the arms' manipulability, in the null space of stage 2's tasks only: with both tool
# twists fixed by (8), that is one elbow swivel per arm, worth about 1 cm of clearance here
# (pr2_link_distance.yaml, where the clearance competes with (8) in stage 2, gains 10 cm).
version: 1
name: pr2_refine
description: PR2, VKC method + a third, lower-priority stage (freeze rows) for the elbow clearance

robot:
  urdf: ../robots/pr2/pr2.urdf
  planar_base: {linear_velocity: 1.0, angular_velocity: 2.0}
  torso: torso_lift_link
  arms:
    - {name: right, tip: r_gripper_tool_frame}
    - {name: left, tip: l_gripper_tool_frame}
  locked: {torso_lift_joint: 0.1}
  initial:
    r_shoulder_pan_joint: -0.4
    r_shoulder_lift_joint: 0.2
    r_upper_arm_roll_joint: -1.2
    r_elbow_flex_joint: -1.2
    r_wrist_flex_joint: -0.8
    l_shoulder_pan_joint: 0.4
    l_shoulder_lift_joint: 0.2
    l_upper_arm_roll_joint: 1.2
    l_elbow_flex_joint: -1.2
    l_wrist_flex_joint: -0.8

vkc:
  joints:
    - {name: vkc_x, type: prismatic, axis: [1, 0, 0]}
    - {name: vkc_y, type: prismatic, axis: [0, 1, 0]}
    - {name: vkc_z, type: prismatic, axis: [0, 0, 1]}
    - {name: vkc_ball, type: spherical}

controller:
  method: vkc_refine
  rate_hz: 200
  stages:
    - name: qp1
      objectives:
        - {type: velocity_norm, weight: 1.0}
        - {type: manipulability, chain: extended, weight: 0.01}
      constraints:
        - {type: admittance, damping: [20, 20, 20, 5, 5, 5], slack_weight: 1000}
        - {type: joint_limits, gain: 1.0, margin: 0.05}
        - {type: velocity_limits}
    - name: qp2
      objectives:
        - {type: velocity_norm, weight: 1.0}
      constraints:
        - {type: coordination, gain: 0.0, slack_weight: 100}
        - {type: closed_loop, gain: 1.0}
        - {type: joint_limits, gain: 1.0, margin: 0.05}
        - {type: velocity_limits}
    - name: qp3                   # secondary tasks; cannot worsen qp2's
      objectives:
        - {type: velocity_norm, weight: 1.0}
        - {type: manipulability, chain: right, weight: 0.01}
        - {type: manipulability, chain: left, weight: 0.01}
      constraints:
        - type: link_distance
          name: elbow_torso
          a: {link: r_elbow_flex_link, radius: 0.08}
          b: {link: torso_lift_link, start: [0, 0, -0.4], end: [0, 0, 0.2], radius: 0.2}
          distance: 0.315           # m between the surfaces (starts at 0.311)
          gain: 1.0
          margin: 0.005
          slack_weight: 1000
        - {type: joint_limits, gain: 1.0, margin: 0.05}
        - {type: velocity_limits}

simulation:
  duration: 10.0
  wrench:
    type: sine
    amplitude: [0, 2, 2, 1, 0, 0]
    frequency: [0, 0.2, 0.2, 0.2, 0, 0]

output:
  log: runs/pr2_refine.mcap

expect:
  - {metric: fallbacks, max: 0}
  - {metric: constraint.elbow_torso.final_violation, max: 1.0e-3}  # the secondary task is met
  - {metric: closed_loop.translation_error.max, max: 1.0e-3}        # qp2's grasp holds

baseline:                         # pytest --vkc-update-baselines rewrites it and prints what changed
  file: baselines/pr2_refine.json
  duration: 6.0                   # the first 6 s (the project's tests run 6 s, vkc_duration)
  trajectories: true
