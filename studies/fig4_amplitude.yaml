# The paper's Fig. 4 comparison as a study: the dual-arm manipulability (12) of the VKC method
# and of master-slave, under the six-axis sine wrench of amplitude 1, 2 and 3 N (N·m).
#   vkc sweep studies/fig4_amplitude.yaml -o sweeps/fig4_amplitude
#   vkc plot sweeps/fig4_amplitude --x amplitude --by method
# Quick look: --set simulation.duration=2
version: 1
name: fig4_amplitude
description: Fig. 4 (VKC vs master-slave) at three wrench amplitudes
spec: ../specs/pr2_fig4_vkc.yaml
axes:
  - name: method                  # each method is its own spec (its own stage layout)
    values:
      - {label: vkc, spec: ../specs/pr2_fig4_vkc.yaml}
      - {label: master_slave, spec: ../specs/pr2_fig4_master_slave.yaml}
  - path: simulation.wrench.amplitude
    name: amplitude
    values:
      - [1, 1, 1, 1, 1, 1]
      - [2, 2, 2, 2, 2, 2]
      - [3, 3, 3, 3, 3, 3]
    labels: ["1", "2", "3"]
metrics:
  - dual_arm_manipulability.cv
  - dual_arm_manipulability.mean
  - closed_loop.translation_error.max
  - twist_difference_norm.max
  - fallbacks
