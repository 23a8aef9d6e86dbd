# The 4-base MCDPR with the true geometry equal to the nominal one (no
# placement, anchor or mass errors, no pulley friction): the reference for
# the fleet over DDS, where the length loop alone must keep every tension
# within its bounds while the EE follows the master's circle.
name: mcdpr_exact_geometry
robot: ../robots/mcdpr_4base_8cable.yaml
seed: 3
duration: 10.0
initial:
  pose: [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
cable: {ea: 1000.0, damping: 2.0, pulley_friction: 0.0, pulley_model: stick_slip}
sensors: {load_cell_full_scale: 49.0, load_cell_noise: 0.02, load_cell_bias: 0.0}
winch: {mode: position, max_speed: 0.2, max_accel: 2.0, counts_per_metre: 65190.0}
bases: {placement_error: 0.0, placement_yaw_error: 0.0, slip: 0.0, odometry_noise: 0.0}
unmodelled: {geometry_error: 0.0, mass_error: 0.0, elasticity: true, pulley_friction: false}
