# The 4-base MCDPR for the bases' reconfiguration (tasks that carry the
# workspace: params/tasks/carry_2m.yaml, l_path.yaml): the true geometry the
# nominal one, and the bases' localization exact (no wheel slip, odometry
# noise or gyro bias), so that what a run measures is the plan and the
# fleet's control, not dead reckoning's drift (docs/TASKS.md).
name: mcdpr_reconfigure
robot: ../robots/mcdpr_4base_8cable.yaml
seed: 3
duration: 10.0
initial:
  pose: [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
cable: {ea: 1000.0, damping: 2.0, pulley_friction: 0.0, pulley_model: stick_slip}
sensors: {load_cell_full_scale: 49.0, load_cell_noise: 0.02, load_cell_bias: 0.0, gyro_noise: 0.0, gyro_bias: 0.0}
winch: {mode: position, max_speed: 0.2, max_accel: 2.0, counts_per_metre: 65190.0}
bases: {placement_error: 0.0, placement_yaw_error: 0.0, slip: 0.0, odometry_noise: 0.0}
unmodelled: {geometry_error: 0.0, mass_error: 0.0, elasticity: true, pulley_friction: false}
# The room: the floor the tasks' plans keep to (their union) and the box of
# l_path.yaml. A base driving off the floor or into the box stops there; a
# cable through it is reported (the summary's bases_blocked,
# cables_through_obstacles).
site:
  floor: {min: [-1.5, -1.5], max: [3.5, 3.0]}
  obstacles:
    - {polygon: [[1.35, -0.15], [1.65, -0.15], [1.65, 0.15], [1.35, 0.15]], height: 0.3}
