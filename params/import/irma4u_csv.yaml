# Mapping of the IRMA 4U self-calibration logs (shared/data/uacdpr-irma4u/*.csv,
# columns in that folder's README) to what the robot's incremental sensors
# publish. Usage:
#   taut bag import-csv --mapping params/import/irma4u_csv.yaml LOG.csv OUT_DIR
# Only incremental quantities are imported: the absolute cable lengths l_i
# are not, and the encoders and swivels start at 0 on the first imported row
# (`relative: true`), as they do when the robot powers up.
time_column: t
# Segment 0 is homing on the mechanical support; 1 is the experiment.
filter: segment == 1
topics:
  # Cable joints: position = cable length increment [m] from the motor
  # encoder (K = -2.676436866832799e-8 m/count, README), effort = load-cell
  # tension [N].
  - topic: /irma4u/cable_joints
    type: sensor_msgs/msg/JointState
    names: [cable_1, cable_2, cable_3, cable_4]
    position:
      - {column: motor_pos_1, scale: -2.676436866832799e-8, relative: true}
      - {column: motor_pos_2, scale: -2.676436866832799e-8, relative: true}
      - {column: motor_pos_3, scale: -2.676436866832799e-8, relative: true}
      - {column: motor_pos_4, scale: -2.676436866832799e-8, relative: true}
    effort: [tau_1, tau_2, tau_3, tau_4]
  # Swivel joints: position = swivel angle increment [rad].
  - topic: /irma4u/swivel_joints
    type: sensor_msgs/msg/JointState
    names: [swivel_1, swivel_2, swivel_3, swivel_4]
    position:
      - {column: sigma_1, relative: true}
      - {column: sigma_2, relative: true}
      - {column: sigma_3, relative: true}
      - {column: sigma_4, relative: true}
  # AHRS: roll and pitch are gravity referenced (absolute by nature), yaw is
  # relative to its value at home; the unit reports R = Rz Ry Rx.
  - topic: /irma4u/ahrs
    type: sensor_msgs/msg/Imu
    frame_id: platform
    orientation_rpy: [roll, pitch, yaw]
  # The force controller's tension set-points [N] (effort).
  - topic: /irma4u/tension_setpoints
    type: sensor_msgs/msg/JointState
    names: [cable_1, cable_2, cable_3, cable_4]
    effort: [tau_target_1, tau_target_2, tau_target_3, tau_target_4]
