# IRMA 4U hanging at the centre of its workspace, position-controlled winches
# holding their lengths, every unmodelled effect on (geometry +-1 mm, mass
# +-1 %, elastic cables, pulley friction) and the paper's sensor noise.
name: irma4u_hold
robot: ../robots/uacdpr_irma4u.yaml
seed: 7
duration: 10.0
time_step: 0.001
initial:
  pose: [0.0, 0.0, 0.8, 0.0, 0.0, 0.0]
  euler: xyz
cable:
  # 4 mm steel-cored line on ~2 m: EA ~ 3e5 N (the simulator default).
  ea: 3.0e5
  damping: 2.0e3
  pulley_friction: 0.02
  # Stick-slip capstan on the swivel pulleys; the winch drums sit 0.3 m
  # below them.
  pulley_model: stick_slip
  drum_length: 0.3
winch:
  mode: position
  counts_per_metre: 37363195.0   # 1 / 2.676436866832799e-8 (the authors' K)
unmodelled:
  geometry_error: 0.001
  mass_error: 0.01
  elasticity: true
  pulley_friction: true
