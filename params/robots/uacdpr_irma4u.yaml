# IRMA 4U: the 4-cable underactuated CDPR of the initial-pose self-calibration
# paper (papers/uacdpr-initial-pose-self-calibration.txt, Table I), with the
# numbers the authors' code uses (shared/data/uacdpr-irma4u/geometry.yaml):
# pulley 4's swivel axis z_4 = -i (Table I's +i is a typo), EE mass 12.992 kg,
# centre of mass P s' = (0, 0, 0.173) m (CAD), inertia from the authors' file.
# Frames: Oxyz inertial, z up; d, i, j, k in Oxyz; anchors in the platform frame.
name: uacdpr_irma4u
gravity: 9.81
platform:
  mass: 12.992
  com: [0.0, 0.0, 0.173]
  inertia: [0.18396111, 0.11544751, 0.1864344]
# The paper states no tension bounds. These enclose the force controller's
# set-points in the real logs (30-118 N) and the paper's Table II (31-171 N)
# with margin; the load cells read to 100 kg (981 N), so the upper bound is a
# choice of the operator, not of the sensor.
tension: {min: 20.0, max: 200.0}
# Underactuated (4 cables): the model tensions impose the equilibrium rows of
# x, y, z and chi (the authors' dependency vector [1 1 1 0 0 1]).
controlled: [x, y, z, yaw]
cables:
  - id: 1
    anchor: [0.075, -0.075, 0.266]
    pulley: {d: [1.065, -1.155, 1.839], i: [0.0, 0.0, -1.0], j: [0.0, 1.0, 0.0], k: [1.0, 0.0, 0.0], radius: 0.03}
  - id: 2
    anchor: [0.075, 0.075, 0.266]
    pulley: {d: [1.066, 1.155, 1.839], i: [0.0, 0.0, -1.0], j: [0.0, 1.0, 0.0], k: [1.0, 0.0, 0.0], radius: 0.03}
  - id: 3
    anchor: [-0.075, 0.075, 0.266]
    pulley: {d: [-1.066, 1.155, 1.839], i: [0.0, 0.0, -1.0], j: [0.0, -1.0, 0.0], k: [-1.0, 0.0, 0.0], radius: 0.03}
  - id: 4
    anchor: [-0.075, -0.075, 0.266]
    pulley: {d: [-1.065, -1.155, 1.839], i: [0.0, 0.0, -1.0], j: [0.0, -1.0, 0.0], k: [-1.0, 0.0, 0.0], radius: 0.03}
