# Reconfiguration (a): carry the EE 2 m along x at z = 0.5 m; parked, the
# bases reach x = 0.5 m at most (docs/TASKS.md).
frame: world
margin: 0.2
limits: {speed: 0.05, accel: 0.2, angular_speed: 0.3, angular_accel: 1.0}
reconfigure: true
floor: {min: [-1.5, -1.5], max: [3.5, 1.5]}
poses:
  - [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
  - [2.0, 0.0, 0.5, 0.0, 0.0, 0.0]
