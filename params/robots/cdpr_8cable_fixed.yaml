# A fully constrained 8-cable CDPR on a fixed 2 m x 2 m x 2 m frame, for tests:
# point-model exits (zero-radius pulleys), cables crossing between upper and
# lower frame corners and the opposite EE corners, the classic layout that
# gives the EE rotational stiffness (cf. IPAnema, CoGiRo). Numbers are round
# test values, not a real machine.
name: cdpr_8cable_fixed
gravity: 9.81
platform:
  mass: 5.0
  com: [0.0, 0.0, 0.0]
  inertia: [0.03, 0.03, 0.03]
tension: {min: 5.0, max: 300.0}
cables:
  # Upper corners (z = 2) to lower EE corners, lower corners (z = 0) to upper EE corners.
  - {id: 1, anchor: [0.1, -0.1, -0.1], pulley: {d: [1.0, -1.0, 2.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
  - {id: 2, anchor: [0.1, 0.1, -0.1], pulley: {d: [1.0, 1.0, 2.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
  - {id: 3, anchor: [-0.1, 0.1, -0.1], pulley: {d: [-1.0, 1.0, 2.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
  - {id: 4, anchor: [-0.1, -0.1, -0.1], pulley: {d: [-1.0, -1.0, 2.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
  - {id: 5, anchor: [0.1, 0.1, 0.1], pulley: {d: [1.0, -1.0, 0.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
  - {id: 6, anchor: [-0.1, 0.1, 0.1], pulley: {d: [1.0, 1.0, 0.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
  - {id: 7, anchor: [-0.1, -0.1, 0.1], pulley: {d: [-1.0, 1.0, 0.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
  - {id: 8, anchor: [0.1, -0.1, 0.1], pulley: {d: [-1.0, -1.0, 0.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
