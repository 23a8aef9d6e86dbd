# A fully constrained 8-cable CDPR on a fixed 2 m x 2 m x 2 m frame, for tests:
# point-model exits (zero-radius pulleys) on a circle of radius sqrt(2) m at
# z = 0 and z = 2 m. Upper cables hold the lower EE corners and lower cables
# the upper ones (stiffness in roll and pitch); each exit sits 20 deg off its
# corner, alternating ahead and behind around the circle and between upper
# and lower, so the cables twist the EE both ways and an all-positive
# internal tension exists (stiffness in yaw; equal twists would make the yaw
# row a multiple of the fz row and W rank deficient). Round test values, not a real machine.
name: cdpr_8cable_fixed
gravity: 9.81
platform:
  mass: 5.0
  com: [0.0, 0.0, 0.0]
  inertia: [0.03, 0.03, 0.03]
tension: {min: 5.0, max: 300.0}
cables:
  - {id: 1, anchor: [0.1, -0.1, -0.1], pulley: {d: [1.2817, -0.5977, 2.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
  - {id: 2, anchor: [0.1, 0.1, -0.1], pulley: {d: [1.2817, 0.5977, 2.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
  - {id: 3, anchor: [-0.1, 0.1, -0.1], pulley: {d: [-1.2817, 0.5977, 2.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
  - {id: 4, anchor: [-0.1, -0.1, -0.1], pulley: {d: [-1.2817, -0.5977, 2.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
  - {id: 5, anchor: [0.1, -0.1, 0.1], pulley: {d: [0.5977, -1.2817, 0.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
  - {id: 6, anchor: [0.1, 0.1, 0.1], pulley: {d: [0.5977, 1.2817, 0.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
  - {id: 7, anchor: [-0.1, 0.1, 0.1], pulley: {d: [-0.5977, 1.2817, 0.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
  - {id: 8, anchor: [-0.1, -0.1, 0.1], pulley: {d: [-0.5977, -1.2817, 0.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.0}}
