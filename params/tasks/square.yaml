# A 20 cm square in the horizontal plane at z = 0.5 m, at 5 cm/s, stopping
# at each corner (docs/TASKS.md).
frame: world
margin: 0.2
limits: {speed: 0.05, accel: 0.2, angular_speed: 0.3, angular_accel: 1.0}
poses:
  - [-0.1, -0.1, 0.5, 0.0, 0.0, 0.0]
  - [0.1, -0.1, 0.5, 0.0, 0.0, 0.0]
  - [0.1, 0.1, 0.5, 0.0, 0.0, 0.0]
  - [-0.1, 0.1, 0.5, 0.0, 0.0, 0.0]
  - [-0.1, -0.1, 0.5, 0.0, 0.0, 0.0]
