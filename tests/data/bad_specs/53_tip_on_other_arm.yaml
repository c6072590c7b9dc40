version: 1
robot:
  urdf: ../../../robots/twoarm/twoarm.urdf
  torso: torso_link
  arms:
    - {name: right, tip: right_tool}
    - {name: left, tip: right_elbow_slide_link}
vkc:
  joints:
    - {name: vx, type: prismatic, axis: [1, 0, 0]}
    - {name: ball, type: spherical}
controller:
  method: vkc
  stages:
    - name: qp1
      objectives:
        - {type: velocity_norm}
      constraints:
        - {type: admittance, damping: [20, 20, 20, 5, 5, 5], slack_weight: 1000}
        - {type: joint_limits, margin: 0.05}
    - name: qp2
      constraints:
        - {type: coordination, slack_weight: 100}
        - {type: closed_loop}
simulation:
  duration: 1.0
