# Reconfiguration (c): an L-shaped 3 m path turning the EE 90 degrees at
# its corner, where a low box stands under the EE (between the bases'
# start and end): the bases zigzag the formation round it, their cables
# clearing the box (docs/TASKS.md, "Reconfiguration"). Elsewhere on the
# way the box would stand where the bases drive or their lower cables run:
# the planner moves the formation, it does not route bases round
# obstacles, and it refuses that L naming the footprint or the cable.
frame: world
margin: 0.2
limits: {speed: 0.05, accel: 0.2, angular_speed: 0.3, angular_accel: 1.0}
reconfigure: true
floor: {min: [-1.5, -1.5], max: [3.0, 3.0]}
obstacles:
  - {polygon: [[1.35, -0.15], [1.65, -0.15], [1.65, 0.15], [1.35, 0.15]], height: 0.3}
poses:
  - [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
  - [1.5, 0.0, 0.5, 0.0, 0.0, 0.0]
  - [1.5, 0.0, 0.5, 0.0, 0.0, 1.5707963267948966]
  - [1.5, 1.5, 0.5, 0.0, 0.0, 1.5707963267948966]
