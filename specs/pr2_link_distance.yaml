# yaml-language-server: $schema=../docs/spec.schema.json
# Self-collision avoidance with capsules on links (type: link_distance) while the PR2 holds an
# object with both hands under the VKC method: the right elbow starts closer to the torso than
# the required clearance, and the soft row swings the elbow out through the arm's null space
# (the grasp holds) until the clearance holds; the forearms stay apart throughout.
version: 1
name: pr2_link_distance
description: PR2, VKC method, admittance + forearm/forearm clearance (link_distance)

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
  method: vkc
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
        - type: link_distance
          name: elbow_torso
          # a sphere at the right elbow against the torso as a vertical capsule; the torso
          # link moves with the base (decided by qp1), the elbow with the arm
          a: {link: r_elbow_flex_link, radius: 0.08}
          b: {link: torso_lift_link, start: [0, 0, -0.4], end: [0, 0, 0.2], radius: 0.2}
          distance: 0.36            # m between the surfaces (starts at 0.31)
          gain: 1.0
          margin: 0.01
          slack_weight: 1000
        - type: link_distance
          name: forearms
          # forearm_roll_link's origin is the elbow; the wrist is 0.321 m along its x axis
          a: {link: r_forearm_roll_link, start: [0, 0, 0], end: [0.321, 0, 0], radius: 0.06}
          b: {link: l_forearm_roll_link, start: [0, 0, 0], end: [0.321, 0, 0], radius: 0.06}
          distance: 0.15            # m between the capsule surfaces (starts at 0.23)
          gain: 1.0
          margin: 0.01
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
  log: runs/pr2_link_distance.mcap

expect:
  - {metric: fallbacks, max: 0}
  - {metric: constraint.elbow_torso.max_violation, max: 0.05}     # never worse than at the start
  - {metric: constraint.elbow_torso.final_violation, max: 1.0e-3}  # reached, then held
  # inside the margin band (d ≤ γ < d + m) the row keeps a small slack while the wrench pushes
  - {metric: constraint.elbow_torso.final_slack_cost, max: 0.05}
  - {metric: constraint.forearms.max_violation, max: 1.0e-3}       # never closer
  - {metric: closed_loop.translation_error.max, max: 1.0e-3}        # the grasp holds

baseline:                         # pytest --vkc-update-baselines rewrites it and prints what changed
  file: baselines/pr2_link_distance.json
  duration: 6.0                   # the first 6 s (the project's tests run 6 s, vkc_duration)
  trajectories: true
