# Reconfiguration (b): turn the EE 90 degrees in yaw in place; parked, 0.2
# rad is already out of reach, so the bases zigzag the formation round with
# it (docs/TASKS.md, "Reconfiguration").
frame: world
margin: 0.2
limits: {speed: 0.05, accel: 0.2, angular_speed: 0.3, angular_accel: 1.0}
reconfigure: true
floor: {min: [-1.5, -1.5], max: [1.5, 1.5]}
poses:
  - [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
  - [0.0, 0.0, 0.5, 0.0, 0.0, 1.5707963267948966]
