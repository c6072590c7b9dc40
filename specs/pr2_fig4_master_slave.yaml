# yaml-language-server: $schema=../docs/spec.schema.json
# The paper's Fig. 4 (master-slave half, Table III): the same wrench as pr2_fig4_vkc.yaml, one
# QP over (q̇s, q̇1, q̇2): the master arm follows the admittance law (6), the slave arm keeps the
# closed loop (2)-(3). The vkc section is not used by the controller; it places F_v, where the
# dual-arm manipulability (12) is measured, exactly as in the VKC run.
version: 1
name: pr2_fig4_master_slave
description: PR2, master-slave method, six-dimensional sine wrench of 1 N (paper Fig. 4, Table III)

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
  method: master_slave
  master: right
  rate_hz: 200
  solver: {name: daqp}
  stages:
    - name: qp                    # Table III: over (q̇s, q̇1, q̇2)
      objectives:
        - {type: velocity_norm, weight: 1.0}
        - {type: manipulability, chain: right, weight: 0.01}
        - {type: manipulability, chain: left, weight: 0.01}
      constraints:
        - {type: admittance, damping: [20, 20, 20, 5, 5, 5], slack_weight: 1000}   # (6)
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
  # Fig. 4, the spread of (12): CV 0.0491 over the run, below VKC's 0.0533 at 1 N (the paper's
  # claim does not hold here; pr2_fig4_vkc.yaml)
  - {metric: dual_arm_manipulability.cv, max: 0.062}
  # measured, not asserted here (a window or lower bound fails shortened runs): {metric: dual_arm_manipulability.cv, during: [0, 5], max: 0.039}     # 1st wrench period: 0.0311
  # measured, not asserted here (a window or lower bound fails shortened runs): {metric: dual_arm_manipulability.cv, during: [15, 20], max: 0.035}   # 4th period: 0.0273
  # Fig. 3's claim holds: the arms' twists differ, ‖J1q̇1 − J2q̇2‖ mean 9.4e-4 (VKC: 9.7e-5);
  # docs/results.md: the difference comes from this closed loop being soft (slack weight 1000)
  - {metric: twist_difference_norm.mean, max: 0.0012}
  - {metric: closed_loop.translation_error.max, max: 0.00052}           # 0.41 mm

output:
  log: runs/pr2_fig4_master_slave.mcap

baseline:                         # pytest --vkc-update-baselines rewrites it and prints what changed
  file: baselines/pr2_fig4_master_slave.json
  duration: 6.0                   # the first 6 s (the project's tests run 6 s, vkc_duration)
  trajectories: true
