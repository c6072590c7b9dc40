# One defect per file: where vkc validate must point (LINE:COL, key path) and a fragment of
# the message it must print. Checked by tests/spec/test_bad_specs.py.
01_syntax_error.yaml:
  at: '8:4'
  message: 'YAML syntax error: while parsing a flow mapping'
  path: ''
02_duplicate_key.yaml:
  at: '5:3'
  message: duplicate key `torso`
  path: robot.torso
03_tab_indent.yaml:
  at: '4:1'
  message: tab character in indentation; YAML indents with spaces only
  path: ''
04_empty.yaml:
  at: null
  message: 'empty spec: expected a mapping with `version: 1`'
  path: ''
05_root_list.yaml:
  at: '1:1'
  message: the spec must be a mapping of keys, not a list
  path: ''
06_unknown_key.yaml:
  at: '20:46'
  message: did you mean `slack_weight`?
  path: controller.stages[0].constraints[1].slak_weight
07_missing_method.yaml:
  at: '13:3'
  message: missing required key `method`
  path: controller.method
08_negative_gain.yaml:
  at: '24:37'
  message: must be > 0 (got -1)
  path: controller.stages[1].constraints[1].gain
09_damping_length.yaml:
  at: '19:39'
  message: must have exactly 6 entries (got 5)
  path: controller.stages[0].constraints[0].damping
10_damping_zero.yaml:
  at: '19:39'
  message: every entry must be > 0 (got [0.0])
  path: controller.stages[0].constraints[0].damping
11_zero_axis.yaml:
  at: '10:41'
  message: must not be the zero vector
  path: vkc.joints[0].axis
12_unknown_constraint_type.yaml:
  at: '20:18'
  message: did you mean `joint_limits`?
  path: controller.stages[0].constraints[1].type
13_bad_method.yaml:
  at: '13:11'
  message: did you mean `vkc`?
  path: controller.method
14_bad_version.yaml:
  at: '1:10'
  message: must be 1 (got 2)
  path: version
15_three_arms.yaml:
  at: '6:5'
  message: must list exactly 2 arms (got 3)
  path: robot.arms
16_same_arm_names.yaml:
  at: '6:5'
  message: arm names must differ (both are `right`)
  path: robot.arms
17_unknown_torso.yaml:
  at: '4:10'
  message: did you mean `torso_link`?
  path: robot.torso
18_tip_not_below_torso.yaml:
  at: '7:25'
  message: '`base_link` does not descend from the torso `torso_link`'
  path: robot.arms[1].tip
19_unknown_locked_joint.yaml:
  at: '6:5'
  message: did you mean `torso_yaw_joint`?
  path: robot.locked.torso_yaw_jiont
20_initial_out_of_limits.yaml:
  at: '6:30'
  message: must be within the URDF limits [-0.05, 0.15] (got 0.5)
  path: robot.initial.right_elbow_slide_joint
21_negative_velocity_limit.yaml:
  at: '6:22'
  message: must be > 0 (got -1)
  path: robot.velocity_limits.torso_yaw_joint
22_vkc_without_section.yaml:
  at: '9:11'
  message: method vkc needs a `vkc` section (the VKC joints)
  path: controller.method
23_vkc_one_stage.yaml:
  at: '15:5'
  message: method vkc needs exactly 2 stages
  path: controller.stages
24_coordination_in_stage1.yaml:
  at: '21:11'
  message: coordination (8) is only for stage 2 of method vkc
  path: controller.stages[0].constraints[2]
25_unknown_obstacle.yaml:
  at: '21:40'
  message: did you mean `pillar`?
  path: controller.stages[0].constraints[2].obstacles[0]
26_manipulability_arm_in_stage1.yaml:
  at: '18:41'
  message: chain must be one of `vkc`, `extended`
  path: controller.stages[0].objectives[1].chain
27_two_spherical.yaml:
  at: '10:5'
  message: at most one spherical joint (got 2)
  path: vkc.joints
28_ramp_target_order.yaml:
  at: '27:73'
  message: must be > t_start = 2.0 (got 1.0)
  path: controller.stages[1].constraints[2].target.t_end
29_piecewise_not_increasing.yaml:
  at: '29:21'
  message: times must increase strictly (point 2 has t = 1.0 after 2.0)
  path: controller.stages[1].constraints[2].target.points
30_csv_missing.yaml:
  at: '27:29'
  message: 'wrench file not found:'
  path: simulation.wrench.path
31_urdf_missing.yaml:
  at: '3:9'
  message: 'URDF file not found:'
  path: robot.urdf
32_expect_no_bound.yaml:
  at: '28:5'
  message: needs at least one of `min`, `max`, `approx`
  path: expect[0]
33_rate_not_number.yaml:
  at: '14:12'
  message: must be a number (got 'fast')
  path: controller.rate_hz
34_base_joint_without_planar_base.yaml:
  at: '6:5'
  message: '`base_x` exists only with robot.planar_base'
  path: robot.initial.base_x
35_virtual_name_clash.yaml:
  at: '10:14'
  message: '`torso_yaw_joint` is already a robot joint; virtual joints need new names'
  path: vkc.joints[0].name
36_height_frame_not_on_arm.yaml:
  at: '25:33'
  message: '`torso_link` does not move with an arm, but stage 2 of method vkc is over'
  path: controller.stages[1].constraints[2].frame
37_common_joints_mismatch.yaml:
  at: '5:18'
  message: must equal the path base_link → torso_link [torso_yaw_joint]
  path: robot.common_joints
38_python_tag.yaml:
  at: '26:13'
  message: unsupported YAML tag `!!python/object/apply:os.system`
  path: simulation.duration
39_zero_decimation.yaml:
  at: '28:15'
  message: must be >= 1 (got 0)
  path: output.decimation
40_duplicate_stage_names.yaml:
  at: '21:13'
  message: duplicate stage name `qp1`
  path: controller.stages[1].name
41_velocity_scale_too_big.yaml:
  at: '25:42'
  message: must be <= 1 (got 1.5)
  path: controller.stages[1].constraints[2].scale
42_nan_duration.yaml:
  at: '26:13'
  message: must be a finite number (got nan)
  path: simulation.duration
43_wrong_wrench_type.yaml:
  at: '27:18'
  message: did you mean `sine`?
  path: simulation.wrench.type
44_mimic_in_initial.yaml:
  at: '6:5'
  message: '`right_finger_joint` mimics `right_wrist_roll_joint`; set `right_wrist_roll_joint` instead'
  path: robot.initial.right_finger_joint
45_soft_joint_limits.yaml:
  at: '20:60'
  message: 'not allowed: this kind is enforced as hard bounds'
  path: controller.stages[0].constraints[1].slack_weight
46_expect_unknown_series.yaml:
  at: '28:14'
  message: did you mean `constraint.closed_loop.violation`?
  path: expect[0].metric
47_expect_unknown_aggregate.yaml:
  at: '28:14'
  message: unknown aggregate `average` of series `dual_arm_manipulability`
  path: expect[0].metric
48_expect_after_end.yaml:
  at: '28:56'
  message: '`after: 1.5` starts at or after the end of the run (simulation.duration 1 s)'
  path: expect[0].after
49_expect_during_beyond.yaml:
  at: '28:57'
  message: '`during: [0.5, 2]` ends after the run (simulation.duration 1 s)'
  path: expect[0].during
50_expect_two_windows.yaml:
  at: '28:5'
  message: 'give one window, `during: [t0, t1]` or `after: t`, not both'
  path: expect[0]
51_expect_unknown_metric.yaml:
  at: '28:14'
  message: did you mean `fallbacks`?
  path: expect[0].metric
52_same_tip.yaml:
  at: '7:25'
  message: 'both arms have the tip `right_tool`: the arms share a tip; give each arm its own tool frame (one link per hand, on separate branches below the torso)'
  path: robot.arms[1].tip
53_tip_on_other_arm.yaml:
  at: '6:5'
  message: 'the tip of arm `left` (`right_elbow_slide_link`) lies on arm `right`''s chain torso_link → right_tool: the arms must be separate branches'
  path: robot.arms
