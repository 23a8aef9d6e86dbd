# Reconfiguration (c): an L-shaped 3 m path past a low box standing between
# the bases' start and end (under the EE's path: the cables clear it). The
# issue's L also turns the EE 90 degrees at the corner, which this robot's
# bases cannot carry (docs/TASKS.md, "Reconfiguration").
frame: world
margin: 0.2
limits: {speed: 0.05, accel: 0.2, angular_speed: 0.3, angular_accel: 1.0}
reconfigure: true
floor: {min: [-1.5, -1.5], max: [3.0, 3.0]}
obstacles:
  - {polygon: [[0.15, -0.15], [0.45, -0.15], [0.45, 0.15], [0.15, 0.15]], height: 0.3}
poses:
  - [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
  - [1.5, 0.0, 0.5, 0.0, 0.0, 0.0]
  - [1.5, 1.5, 0.5, 0.0, 0.0, 0.0]
