# The HTLCA paper's moving experiment (Fig. 7), in kind: while the EE
# follows its path, the four bases scatter and gather -- each drives 10 cm
# along its diagonal, in and back out, three times -- and localise by wheel
# odometry + gyro (EKF) only, so wheel slip turns into localization error
# (the paper saw ~50 mm). Cables, winches and sensors as the parked scenario.
name: mcdpr_moving
robot: ../robots/mcdpr_4base_8cable.yaml
seed: 21
duration: 22.0
initial:
  pose: [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
  # A fleet powers on holding the EE where its cables are: at rest on the
  # true geometry (placement errors and all), no cable stretched; the master
  # then pretensions to the TDA's tensions.
  start: equilibrium
  # The winches were homed against the model: the bases know their cables'
  # lengths as well as the nominal geometry gives them (the paper's case:
  # length-only control then overloads and slackens cables).
  winch_zero: nominal
# Effective axial stiffness of line + winch + mast compliance (see
# mcdpr_parked_hold.yaml).
# Exit pulleys as the parked scenario: stick-slip, mu 0.02, 0.5 m drum side.
cable: {ea: 1000.0, damping: 2.0, pulley_friction: 0.02, pulley_model: stick_slip, drum_length: 0.5}
sensors: {load_cell_full_scale: 49.0, load_cell_noise: 0.02, load_cell_bias: 0.01}
winch: {mode: position, max_speed: 0.2, max_accel: 2.0, counts_per_metre: 65190.0}
bases:
  placement_error: 0.005
  # Wheel slip under cable load on a smooth floor (sigma of each base's
  # share): the wheels creep toward the cables' pull, losing distance
  # driving out and gaining it driving back, so the error of the three
  # scatter-and-gather runs adds up (~40-70 mm here, the paper's ~50 mm).
  slip: 0.05
  max_speed: 0.1
  # Waypoints [t, x, y, yaw], t from when the fleet may drive (the master's
  # drive_from, 0.5 s after pretensioning).
  paths:
    - [[5.0, 0.8707, -0.8707, 2.356194], [8.0, 0.8000, -0.8000, 2.356194], [11.0, 0.8707, -0.8707, 2.356194], [14.0, 0.8000, -0.8000, 2.356194], [17.0, 0.8707, -0.8707, 2.356194], [20.0, 0.8000, -0.8000, 2.356194]]
    - [[5.0, 0.8707, 0.8707, -2.356194], [8.0, 0.8000, 0.8000, -2.356194], [11.0, 0.8707, 0.8707, -2.356194], [14.0, 0.8000, 0.8000, -2.356194], [17.0, 0.8707, 0.8707, -2.356194], [20.0, 0.8000, 0.8000, -2.356194]]
    - [[5.0, -0.8707, 0.8707, -0.785398], [8.0, -0.8000, 0.8000, -0.785398], [11.0, -0.8707, 0.8707, -0.785398], [14.0, -0.8000, 0.8000, -0.785398], [17.0, -0.8707, 0.8707, -0.785398], [20.0, -0.8000, 0.8000, -0.785398]]
    - [[5.0, -0.8707, -0.8707, 0.785398], [8.0, -0.8000, -0.8000, 0.785398], [11.0, -0.8707, -0.8707, 0.785398], [14.0, -0.8000, -0.8000, 0.785398], [17.0, -0.8707, -0.8707, 0.785398], [20.0, -0.8000, -0.8000, 0.785398]]
