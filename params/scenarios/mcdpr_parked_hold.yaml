# The 4-base MCDPR parked with the HTLCA paper's ~5 mm placement error, its
# winches holding the lengths of the nominal equilibrium. Thin Dyneema lines
# and Dynamixel winches (4096 counts/rev, 10 mm drum).
name: mcdpr_parked_hold
robot: ../robots/mcdpr_4base_8cable.yaml
seed: 11
duration: 10.0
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
# Effective axial stiffness of line + winch + mast compliance: the HTLCA
# paper's length-only runs saw peaks of ~6 N (613 gf) from ~5 mm placement
# errors on ~1 m cables, i.e. ~700-1000 N/m per cable, so EA ~ 1000 N.
# Exit pulleys: stick-slip capstan (Coulomb friction mu 0.02 over the wrap
# angle from the geometry), 0.5 m of line from the drum up the base's mast
# to the pulley.
cable: {ea: 1000.0, damping: 2.0, pulley_friction: 0.02, pulley_model: stick_slip, drum_length: 0.5}
# 5 kg load cells (the 100 kg default would drown 2-3 N tensions in noise).
sensors: {load_cell_full_scale: 49.0, load_cell_noise: 0.02, load_cell_bias: 0.01}
winch: {mode: position, max_speed: 0.2, max_accel: 2.0, counts_per_metre: 65190.0}
bases: {placement_error: 0.005}
