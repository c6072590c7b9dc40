# yaml-language-server: $schema=../docs/spec.schema.json
# The paper's Fig. 4 (master-slave half) in the strict two-stage reading of Table III and
# Sec. III-C: first the base and the master arm alone follow the admittance law (6)
# (B_1 [q̇s; q̇1] = V_bv), then the slave arm alone keeps the closed loop (2)-(3) with q̇s and
# q̇1 fixed. pr2_fig4_master_slave.yaml is the other reading, one QP whose closed-loop rows act
# on both arms. What this reading implies: the slave arm alone must absorb the whole relative
# motion, so it meets its joint limits sooner and the grasp can open (docs/results.md).
version: 1
name: pr2_fig4_master_slave_strict
description: PR2, strict two-stage master-slave (Table III), six-dimensional sine wrench of 1 N (paper Fig. 4)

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
  method: master_slave_strict
  master: right
  rate_hz: 200
  solver: {name: daqp}
  stages:
    - name: master                # (q̇s, q̇1): the base and the master arm follow (6)
      objectives:
        - {type: velocity_norm, weight: 1.0}
        - {type: manipulability, chain: right, weight: 0.01}
      constraints:
        - {type: admittance, damping: [20, 20, 20, 5, 5, 5], slack_weight: 1000}   # (6)
        - {type: joint_limits, gain: 1.0, margin: 0.05}
        - {type: velocity_limits}
    - name: slave                 # (q̇2): the slave keeps the closed loop, q̇s and q̇1 fixed
      objectives:
        - {type: velocity_norm, weight: 1.0}
        - {type: manipulability, chain: left, weight: 0.01}
      constraints:
        - {type: closed_loop, gain: 1.0, slack_weight: 1000}                       # (2)-(3)
        - {type: joint_limits, gain: 1.0, margin: 0.05}
        - {type: velocity_limits}

simulation:
  duration: 20.0
  wrench:                         # six-dimensional sine, 1 N (N·m) on every axis (Sec. V-B.1)
    type: sine
    amplitude: [1, 1, 1, 1, 1, 1]
    frequency: [0.2, 0.2, 0.2, 0.2, 0.2, 0.2]
    phase: [0, 0.5, 1.0, 1.5, 2.0, 2.5]

expect:                           # measured on this spec (20 s, docs/results.md); upper bounds ≈ measured + 25 % over the run
  - {metric: fallbacks, max: 0}
  # the grasp opens: the slave alone cannot keep the closed loop, 2.1 mm in the first 6 s and
  # 5.8 mm over the run (one-QP master-slave: 0.41 mm)
  # measured, not asserted here (a window or lower bound fails shortened runs): {metric: closed_loop.translation_error.max, during: [0, 6], min: 0.0016}
  - {metric: closed_loop.translation_error.max, max: 0.0073}
  # in this reading the paper's Fig. 4 claim holds: (12) varies far more than under VKC
  # (CV 0.0533 over the run): 0.190 over the run, 0.272 in the 4th wrench period
  # measured, not asserted here (a window or lower bound fails shortened runs): {metric: dual_arm_manipulability.cv, during: [10, 20], min: 0.17}    # 0.224
  # measured, not asserted here (a window or lower bound fails shortened runs): {metric: dual_arm_manipulability.cv, during: [0, 5], max: 0.051}     # 0.0405

output:
  log: runs/pr2_fig4_master_slave_strict.mcap

baseline:                         # pytest --vkc-update-baselines rewrites it and prints what changed
  file: baselines/pr2_fig4_master_slave_strict.json
  duration: 6.0                   # the first 6 s (the project's tests run 6 s, vkc_duration)
  trajectories: true
