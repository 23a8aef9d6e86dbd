# The 4-base MCDPR with cables held while base 1 drives 5 cm away and back:
# wheel slip makes its odometry drift from the truth, and the held cables
# show what driving without tension feedback does to the tensions.
name: mcdpr_bases_drive
robot: ../robots/mcdpr_4base_8cable.yaml
seed: 5
duration: 6.0
initial:
  pose: [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
# Effective axial stiffness of line + winch + mast compliance: the HTLCA
# paper's length-only runs saw peaks of ~6 N (613 gf) from ~5 mm placement
# errors on ~1 m cables, i.e. ~700-1000 N/m per cable, so EA ~ 1000 N.
cable: {ea: 1000.0, damping: 2.0, pulley_model: stick_slip, drum_length: 0.5}
# 5 kg load cells (the 100 kg default would drown 2-3 N tensions in noise).
sensors: {load_cell_full_scale: 49.0, load_cell_noise: 0.02, load_cell_bias: 0.01}
winch: {mode: position, max_speed: 0.2, max_accel: 2.0, counts_per_metre: 65190.0}
bases:
  placement_error: 0.005
  slip: 0.03
  paths:
    # [t, x, y, yaw] per base; base 1 backs off along its diagonal and returns.
    - [[2.0, 0.835, -0.835, 2.356194490192345], [4.0, 0.8, -0.8, 2.356194490192345]]
    - []
    - []
    - []
