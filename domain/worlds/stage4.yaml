# TurtleBot3 stage 4 ("plaza"): a 4.7 m square with eight inner walls. Harder extra world.
name: stage4
description: Square with inner wall faces at +-2.35 and eight 1.0 x 0.15 inner walls (TurtleBot3 stage 4).
bounds: {xmin: -2.35, xmax: 2.35, ymin: -2.35, ymax: 2.35}
spawn: {x: -0.7, y: 0.0, yaw: 0.0}
walls:
  - {center: [2.425, 0.0], size: [0.15, 4.85]}
  - {center: [-2.425, 0.0], size: [0.15, 4.85]}
  - {center: [0.0, 2.425], size: [4.85, 0.15]}
  - {center: [0.0, -2.425], size: [4.85, 0.15]}
  - {center: [-1.937, -1.467], size: [1.0, 0.15], yaw_deg: 0}
  - {center: [-0.22, -1.866], size: [1.0, 0.15], yaw_deg: -90}
  - {center: [1.195, -1.002], size: [1.0, 0.15], yaw_deg: 90}
  - {center: [1.288, 1.93], size: [1.0, 0.15], yaw_deg: -90}
  - {center: [1.911, 0.463], size: [1.0, 0.15], yaw_deg: 0}
  - {center: [0.204, 0.215], size: [1.0, 0.15], yaw_deg: -90}
  - {center: [-1.064, 1.548], size: [1.0, 0.15], yaw_deg: 0}
  - {center: [-1.502, 0.092], size: [1.0, 0.15], yaw_deg: -90}
cylinders: []
training_goals: {xmin: -2.1, xmax: 2.1, ymin: -2.1, ymax: 2.1, clearance: 0.3}
evaluation_goals: [[-2.0, 2.0], [2.0, -2.0], [2.0, 1.2], [-1.9, -2.0]]
markers:
  dictionary: DICT_APRILTAG_36h11
  size: 0.15
  items:
    - {id: 100, center: [-2.1, -2.1]}
    - {id: 101, center: [2.1, -2.1]}
    - {id: 102, center: [2.1, 2.1]}
    - {id: 103, center: [-2.1, 2.1]}
