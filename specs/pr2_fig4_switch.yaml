# yaml-language-server: $schema=../docs/spec.schema.json
# The paper's Fig. 4 as its caption describes it: one run that switches method. The VKC method
# (Algorithm 1, Tables I and II) drives until 10 s, then the master-slave method (Table III,
# one QP) takes over from the posture the VKC reached; the blue line of the paper's figure is
# the switch, drawn by vkc plot from the /events channel. Every phase's QPs are built before the
# first tick; q carries across. Compare phase.vkc.* with phase.master_slave.* in the summary.
version: 1
name: pr2_fig4_switch
description: PR2, VKC until 10 s then master-slave, six-dimensional sine wrench of 1 N (paper Fig. 4)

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

phases:
  - start: 10.0                    # the switch: master-slave from 10 s on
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

expect:                           # measured on this spec (20 s, docs/results.md); upper bounds ≈ measured + 25 % over the run
  - {metric: fallbacks, max: 0}
  # Fig. 4's caption, one run: (12)'s CV per wrench period is 0.0231, 0.0245 under VKC and
  # 0.0267, 0.0255 after the switch: higher under master-slave, by 5-15 % only at 1 N
  # measured, not asserted here (a window or lower bound fails shortened runs): {metric: dual_arm_manipulability.cv, during: [0, 5], max: 0.029}
  # measured, not asserted here (a window or lower bound fails shortened runs): {metric: dual_arm_manipulability.cv, during: [10, 15], max: 0.034}
  # measured, not asserted here (a window or lower bound fails shortened runs): {metric: dual_arm_manipulability.cv, during: [10, 20], max: 0.040}   # 0.0315 (VKC 0-10 s: 0.0297)
  # Fig. 3 in one run: the twists agree under VKC (9.3e-5) and differ after the switch (8.9e-4)
  # measured, not asserted here (a window or lower bound fails shortened runs): {metric: twist_difference_norm.mean, during: [0, 9.99], max: 0.00012}
  # measured, not asserted here (a window or lower bound fails shortened runs): {metric: twist_difference_norm.mean, during: [10, 20], min: 0.00071}

output:
  log: runs/pr2_fig4_switch.mcap

baseline:                         # pytest --vkc-update-baselines rewrites it and prints what changed
  file: baselines/pr2_fig4_switch.json
  duration: 6.0                   # the project's tests run 6 s; tests/sim/test_phases.py covers the switch
  trajectories: true
