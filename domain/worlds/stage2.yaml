# TurtleBot3 stage 2: stage 1 plus four cylinders.
name: stage2
description: Stage 1 square with four cylinders r = 0.15 at (+-0.6, +-0.6) (TurtleBot3 stage 2).
bounds: {xmin: -1.85, xmax: 1.85, ymin: -1.85, ymax: 1.85}
spawn: {x: 0.0, y: 0.0, yaw: 0.0}
walls:
  - {center: [1.925, 0.0], size: [0.15, 3.85]}
  - {center: [-1.925, 0.0], size: [0.15, 3.85]}
  - {center: [0.0, 1.925], size: [3.85, 0.15]}
  - {center: [0.0, -1.925], size: [3.85, 0.15]}
cylinders:
  - {center: [0.6, 0.6], radius: 0.15}
  - {center: [0.6, -0.6], radius: 0.15}
  - {center: [-0.6, 0.6], radius: 0.15}
  - {center: [-0.6, -0.6], radius: 0.15}
training_goals: {xmin: -1.65, xmax: 1.65, ymin: -1.65, ymax: 1.65, clearance: 0.3}
evaluation_goals: [[-1.5, 1.5], [-1.5, -1.5], [1.5, -1.5], [1.5, 1.5]]
markers:
  dictionary: DICT_APRILTAG_36h11
  size: 0.15
  items:
    - {id: 100, center: [-1.6, -1.6]}
    - {id: 101, center: [1.6, -1.6]}
    - {id: 102, center: [1.6, 1.6]}
    - {id: 103, center: [-1.6, 1.6]}
