# MCDPR of the HTLCA paper's kind (papers/mcdpr-hybrid-tension-length-control.txt):
# 4 mobile bases, 2 winches each (an upper and a lower exit), 8 cables to a
# 6-DoF EE. The paper gives no dimensions, so sizes are chosen for a table-top
# fleet of small mobile robots with Dynamixel winches, and the tension range
# is taken from its measurements: Table 1 reports mean targets of a few
# hundred gf and peaks of 249-613 gf, so bounds 0.5-5 N (51-510 gf) and
# f_ref = 2.75 N (280 gf, Eq. 9).
name: mcdpr_4base_8cable
gravity: 9.81
platform:
  # A 3D-printed 10 cm cube with a small payload.
  mass: 0.3
  com: [0.0, 0.0, 0.0]
  inertia: [0.0005, 0.0005, 0.0005]
tension: {min: 0.5, max: 5.0}
# The winches (for hardware backends): a 20 mm drum on an XM430's horn, 4096
# counts per revolution, so 15 um of cable per count; reeling at up to
# 0.2 m/s and 2 m/s^2 (the simulated winches' limits, what a path is
# checked and a carry's legs are timed against).
winch: {drum_radius: 0.01, counts_per_rev: 4096, max_speed: 0.2, max_accel: 2.0}
bases:
  # Parked on the corners of a 1.6 m square, facing its centre (yaw toward the
  # origin). Mass and footprint of a small differential-drive robot with a
  # 1 m mast (TurtleBot-class): 4 kg, 0.30 m x 0.26 m.
  - {id: 1, pose: [0.8, -0.8, 2.356194490192345], mass: 4.0, footprint: [0.15, 0.13]}
  - {id: 2, pose: [0.8, 0.8, -2.356194490192345], mass: 4.0, footprint: [0.15, 0.13]}
  - {id: 3, pose: [-0.8, 0.8, -0.7853981633974483], mass: 4.0, footprint: [0.15, 0.13]}
  - {id: 4, pose: [-0.8, -0.8, 0.7853981633974483], mass: 4.0, footprint: [0.15, 0.13]}
# Pulleys in the base frame (x toward the square's centre, z up): the upper
# exit on a mast at 1.0 m, the lower at 0.1 m, 12 cm either side of the base
# centre line (upper left on bases 1 and 3, right on 2 and 4); 15 mm swivel
# pulleys whose swivel axis is the mast (the cable runs up or down it from the
# winch). Both cables of a base hold the EE corner on its side, the upper one
# the bottom corner and the lower one the top corner, so each pair crosses
# (stiffness in roll and pitch), and the alternating sideways offsets twist
# the EE both ways (stiffness in yaw).
cables:
  - {id: 1, base: 1, anchor: [0.05, -0.05, -0.05], pulley: {d: [0.05, 0.12, 1.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.015}}
  - {id: 2, base: 1, anchor: [0.05, -0.05, 0.05], pulley: {d: [0.05, -0.12, 0.1], i: [1, 0, 0], j: [0, -1, 0], k: [0, 0, -1], radius: 0.015}}
  - {id: 3, base: 2, anchor: [0.05, 0.05, -0.05], pulley: {d: [0.05, -0.12, 1.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.015}}
  - {id: 4, base: 2, anchor: [0.05, 0.05, 0.05], pulley: {d: [0.05, 0.12, 0.1], i: [1, 0, 0], j: [0, -1, 0], k: [0, 0, -1], radius: 0.015}}
  - {id: 5, base: 3, anchor: [-0.05, 0.05, -0.05], pulley: {d: [0.05, 0.12, 1.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.015}}
  - {id: 6, base: 3, anchor: [-0.05, 0.05, 0.05], pulley: {d: [0.05, -0.12, 0.1], i: [1, 0, 0], j: [0, -1, 0], k: [0, 0, -1], radius: 0.015}}
  - {id: 7, base: 4, anchor: [-0.05, -0.05, -0.05], pulley: {d: [0.05, -0.12, 1.0], i: [1, 0, 0], j: [0, 1, 0], k: [0, 0, 1], radius: 0.015}}
  - {id: 8, base: 4, anchor: [-0.05, -0.05, 0.05], pulley: {d: [0.05, 0.12, 0.1], i: [1, 0, 0], j: [0, -1, 0], k: [0, 0, -1], radius: 0.015}}
