# yaml-language-server: $schema=../docs/spec.schema.json
# The paper's Fig. 5: multiple-constraint satisfaction with the VKC method (Tables I and II).
# Sine force on y and z and torque about x; the base starts too close to an obstacle and the
# right tool frame too high. Over time (10) and (11) become satisfied and the slack costs vanish.
version: 1
name: pr2_fig5
description: PR2, VKC method, admittance + obstacle + end-effector height (paper Fig. 5)

robot:
  urdf: ../robots/pr2/pr2.urdf
  planar_base:                    # virtual x, y, θ above the URDF root: the common chain
    linear_velocity: 1.0          # m/s, limit of each base-frame translational component
    angular_velocity: 2.0         # rad/s
  torso: torso_lift_link
  arms:
    - name: right
      tip: r_gripper_tool_frame
    - name: left
      tip: l_gripper_tool_frame
  locked:
    torso_lift_joint: 0.1         # held fixed: 3 + 7 + 7 = 17 DOF, as in the paper
  initial:
    r_shoulder_pan_joint: -0.4
    r_shoulder_lift_joint: 0.2
    r_upper_arm_roll_joint: -1.2
    r_elbow_flex_joint: -1.2
    r_forearm_roll_joint: 0.0
    r_wrist_flex_joint: -0.8
    r_wrist_roll_joint: 0.0
    l_shoulder_pan_joint: 0.4
    l_shoulder_lift_joint: 0.2
    l_upper_arm_roll_joint: 1.2
    l_elbow_flex_joint: -1.2
    l_forearm_roll_joint: 0.0
    l_wrist_flex_joint: -0.8
    l_wrist_roll_joint: 0.0

vkc:                              # three prismatic joints and a spherical joint (Sec. V-A)
  joints:
    - {name: vkc_x, type: prismatic, axis: [1, 0, 0]}
    - {name: vkc_y, type: prismatic, axis: [0, 1, 0]}
    - {name: vkc_z, type: prismatic, axis: [0, 0, 1]}
    - {name: vkc_ball, type: spherical}

controller:
  method: vkc
  rate_hz: 200
  solver: {name: daqp}
  stages:
    - name: qp1                   # Table I: over (q̇s, χ̇)
      objectives:
        - {type: velocity_norm, weight: 1.0}
        - {type: manipulability, chain: extended, weight: 0.01}
      constraints:
        - {type: admittance, damping: [20, 20, 20, 5, 5, 5], slack_weight: 1000}
        - type: obstacle
          frame: base_footprint
          obstacles: [pillar]     # from simulation.obstacles
          distance: 1.0
          gain: 1.0
          margin: 0.02
          slack_weight: 100
        - {type: joint_limits, gain: 1.0, margin: 0.05}
        - {type: velocity_limits}
    - name: qp2                   # Table II: over (q̇1, q̇2), χ̇ from qp1 as data
      objectives:
        - {type: velocity_norm, weight: 1.0}
        - {type: manipulability, chain: right, weight: 0.01}
        - {type: manipulability, chain: left, weight: 0.01}
      constraints:
        # The paper's form (gain 0): while the height task moves the right tool, the arms
        # leave the VKC through this slack; once (11) holds, the slack returns to zero.
        - {type: coordination, gain: 0.0, slack_weight: 100}
        - {type: closed_loop, gain: 1.0}
        - type: height
          frame: r_gripper_tool_frame
          reference: torso_lift_link
          axis: z
          sense: "<="
          target: -0.05
          gain: 1.0
          margin: 0.01
          slack_weight: 1000
        - {type: joint_limits, gain: 1.0, margin: 0.05}
        - {type: velocity_limits}

simulation:
  duration: 20.0
  wrench:
    type: sine
    amplitude: [0, 2, 2, 1, 0, 0]   # N (force x, y, z), N·m (torque x, y, z)
    frequency: [0, 0.2, 0.2, 0.2, 0, 0]
    phase: [0, 0, 0, 0, 0, 0]
  obstacles:
    - {type: cylinder, name: pillar, center: [1.2, 0.0], radius: 0.3}

output:
  log: runs/pr2_fig5.mcap
  decimation: 1

expect:                           # the paper's Fig. 5 claims: vkc run, vkc check and pytest check them
  - {metric: fallbacks, max: 0}
  - {metric: constraint.obstacle.violation.max, after: 5.0, max: 1.0e-3}   # (10) holds from 5 s on
  - {metric: constraint.height.violation.max, after: 5.0, max: 1.0e-3}     # (11) holds from 5 s on
  - {metric: constraint.obstacle.slack_cost.max, after: 5.0, max: 1.0e-3}  # slack costs -> 0
  - {metric: constraint.height.slack_cost.max, after: 5.0, max: 1.0e-3}
  - {metric: constraint.obstacle.final_violation, max: 1.0e-3}     # satisfied at the end
  - {metric: constraint.height.final_violation, max: 1.0e-3}
  - {metric: constraint.coordination.final_slack_cost, max: 1.0e-2}
  - {metric: closed_loop.translation_error.max, max: 1.0e-3}       # the grasp holds
  - {metric: chi_dot_norm.max, max: 0.5}                          # χ̇ stays small

baseline:                         # pytest --vkc-update-baselines rewrites it and prints what changed
  file: baselines/pr2_fig5.json
  duration: 6.0                   # the first 6 s (the project's tests run 6 s, vkc_duration)
  trajectories: true
