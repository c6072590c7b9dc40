# The paper's evidence (Figs. 3-5) as one study: docs/results.md is generated from it.
#   vkc sweep studies/paper_evidence.yaml -o sweeps/paper_evidence -j 2
#   python -m vkctask.plot.results sweeps/paper_evidence -o docs/results.md
# Axes: the reading of each method (method, arm-manipulability weight, coordination gain,
# closed-loop slack, switch time) x wrench amplitude 1, 2, 3 N (N·m) x three initial postures;
# plus the Fig. 5 run. Every run is the shipped spec with the overrides below (each run's
# metrics file lists them), and its spec hash is printed beside each number on the page.
# The spec's own expect: claims are about its shipped conditions, so the study drops them.
version: 1
name: paper_evidence
description: Figs. 3-5 of the paper - readings x amplitude x posture, and the Fig. 5 run
set:
  expect: []
axes:
  - name: reading
    values:
      # Algorithm 1 (Tables I-II) as shipped: arm manipulability weight 0.01, coordination gain 1
      - {label: vkc, spec: ../specs/pr2_fig4_vkc.yaml}
      # the arms' manipulability weight 10 (both arms, stage 2)
      - label: vkc_w10
        spec: ../specs/pr2_fig4_vkc.yaml
        set:
          controller.stages[1].objectives[1].weight: 10
          controller.stages[1].objectives[2].weight: 10
      # coordination gain k = 0: Eq. (8) as printed (velocities only)
      - label: vkc_k0
        spec: ../specs/pr2_fig4_vkc.yaml
        set:
          controller.stages[1].constraints[0].gain: 0
      # master-slave, one QP (Table III): closed loop soft (slack weight 1000) on both arms
      - {label: ms, spec: ../specs/pr2_fig4_master_slave.yaml}
      - label: ms_w10
        spec: ../specs/pr2_fig4_master_slave.yaml
        set:
          controller.stages[0].objectives[1].weight: 10
          controller.stages[0].objectives[2].weight: 10
      # the closed loop hard, as VKC's is: the slack matched across methods
      - label: ms_hard
        spec: ../specs/pr2_fig4_master_slave.yaml
        set:
          controller.stages[0].constraints[1].slack_weight: null
      # master-slave read strictly: (q̇s, q̇1) with (6), then q̇2 alone with (2)-(3)
      - {label: strict, spec: ../specs/pr2_fig4_master_slave_strict.yaml}
      - label: strict_w10
        spec: ../specs/pr2_fig4_master_slave_strict.yaml
        set:
          controller.stages[0].objectives[1].weight: 10
          controller.stages[1].objectives[1].weight: 10
      # Fig. 4's caption: one run, VKC then master-slave from the switch time on
      - {label: switch10, spec: ../specs/pr2_fig4_switch.yaml}
      - label: switch5
        spec: ../specs/pr2_fig4_switch.yaml
        set:
          phases[0].start: 5.0
      - label: switch15
        spec: ../specs/pr2_fig4_switch.yaml
        set:
          phases[0].start: 15.0
  - path: simulation.wrench.amplitude
    name: amplitude
    values:
      - [1, 1, 1, 1, 1, 1]
      - [2, 2, 2, 2, 2, 2]
      - [3, 3, 3, 3, 3, 3]
    labels: ["1", "2", "3"]
  - name: posture
    values:
      - {label: home, set: {}}
      # both elbows bent further, wrists straighter
      - label: elbows_bent
        set:
          robot.initial.r_elbow_flex_joint: -1.6
          robot.initial.l_elbow_flex_joint: -1.6
          robot.initial.r_wrist_flex_joint: -0.5
          robot.initial.l_wrist_flex_joint: -0.5
      # an asymmetric grasp: the right arm stretched, the left arm bent
      - label: asymmetric
        set:
          robot.initial.r_shoulder_lift_joint: 0.4
          robot.initial.r_elbow_flex_joint: -0.9
          robot.initial.l_elbow_flex_joint: -1.5
          robot.initial.l_wrist_flex_joint: -0.6
combinations:
  # Fig. 5: obstacle (10) and height (11) with Algorithm 1, as shipped
  - {spec: ../specs/pr2_fig5.yaml, set: {}}
metrics:
  - dual_arm_manipulability.cv
  - dual_arm_manipulability.period_cv.mean
  - dual_arm_manipulability.mean
  - manipulability_gap.mean
  - dual_arm_ratio.mean
  - twist_difference_norm.mean
  - tool_velocity_difference_norm.mean
  - closed_loop.translation_error.max
  - vkc_drift.translation.max
  - fallbacks
