# yaml-language-server: $schema=../docs/spec.schema.json
# The paper's Fig. 4 (VKC half): six-dimensional sine wrench of amplitude 1 into the admittance
# law (4), Algorithm 1 with Tables I and II, no obstacle and no height constraint. Compare the
# dual-arm manipulability (12) with pr2_fig4_master_slave.yaml; --set the amplitude for 2 and 3 N.
version: 1
name: pr2_fig4_vkc
description: PR2, VKC method, six-dimensional sine wrench of 1 N (paper Fig. 4)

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
        - {type: joint_limits, gain: 1.0, margin: 0.05}
        - {type: velocity_limits}
    - name: qp2                   # Table II: over (q̇1, q̇2), χ̇ from qp1 as data
      objectives:
        - {type: velocity_norm, weight: 1.0}
        - {type: manipulability, chain: right, weight: 0.01}
        - {type: manipulability, chain: left, weight: 0.01}
      constraints:
        - {type: coordination, gain: 1.0, slack_weight: 1000}
        - {type: closed_loop, gain: 1.0}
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
  # Fig. 4, the spread of (12): CV 0.0533 over the run. Master-slave as one QP measures 0.0491
  # (pr2_fig4_master_slave.yaml): at 1 N from this posture the paper's "VKC varies less" does
  # not hold; over the study's amplitudes and postures it holds in some conditions only.
  - {metric: dual_arm_manipulability.cv, max: 0.067}
  # measured, not asserted here (a window or lower bound fails shortened runs): {metric: dual_arm_manipulability.cv, during: [0, 5], max: 0.029}     # 1st wrench period: 0.0231
  # measured, not asserted here (a window or lower bound fails shortened runs): {metric: dual_arm_manipulability.cv, during: [15, 20], max: 0.045}   # 4th period: 0.0361
  # the overlap of the arms' (9): |γ1 − γ2|/(γ1 + γ2) at most 0.061 (master-slave: 0.027, closer)
  - {metric: manipulability_gap.max, max: 0.077}
  # Fig. 3's contrast holds: under (8) the arms' twists agree, ‖J1q̇1 − J2q̇2‖ ≤ 1.5e-4 (one-QP
  # master-slave: 1.4e-3)
  - {metric: twist_difference_norm.max, max: 0.00019}
  # coordination gain 1 keeps the tool frames on the VKC: drift 0.91 mm, closed loop 0.057 mm
  - {metric: vkc_drift.translation.max, max: 0.0012}
  - {metric: closed_loop.translation_error.max, max: 0.000072}

output:
  log: runs/pr2_fig4_vkc.mcap

baseline:                         # pytest --vkc-update-baselines rewrites it and prints what changed
  file: baselines/pr2_fig4_vkc.json
  duration: 6.0                   # the first 6 s (the project's tests run 6 s, vkc_duration)
  trajectories: true
