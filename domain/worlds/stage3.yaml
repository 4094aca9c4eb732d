# "Complex geometry" 4 m arena of the paper's third training world.
name: stage3
description: 4 x 4 m arena, x in [0, 4], y in [-4, 0], with three rotated inner boxes.
bounds: {xmin: 0.0, xmax: 4.0, ymin: -4.0, ymax: 0.0}
spawn: {x: 0.5, y: -0.5, yaw: 0.0}
walls:
  - {center: [4.075, -2.0], size: [0.15, 4.3]}
  - {center: [-0.075, -2.0], size: [0.15, 4.3]}
  - {center: [2.0, 0.075], size: [4.3, 0.15]}
  - {center: [2.0, -4.075], size: [4.3, 0.15]}
  - {center: [1.953, -1.913], size: [0.85, 0.40], yaw_deg: 52}
  - {center: [1.354, -2.243], size: [0.95, 0.40], yaw_deg: 142}
  - {center: [2.127, -1.252], size: [0.95, 0.40], yaw_deg: 141}
cylinders: []
training_goals: {xmin: 0.25, xmax: 3.75, ymin: -3.75, ymax: -0.25, clearance: 0.3}
evaluation_goals: [[0.5, -3.5], [3.5, -3.5], [3.5, -0.5], [2.7, -2.0]]
markers:
  dictionary: DICT_APRILTAG_36h11
  size: 0.15
  items:
    - {id: 100, center: [0.2, -3.8]}
    - {id: 101, center: [3.8, -3.8]}
    - {id: 102, center: [3.8, -0.2]}
    - {id: 103, center: [0.2, -0.2]}
