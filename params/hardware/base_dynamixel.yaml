# A mobile base on hardware: Dynamixel X-series winches on a U2D2 (or any
# RS-485/TTL adapter) and the load cells' board (firmware/loadcell). Copy it
# per base, set the ids and signs, then write the load cells' calibration
# with `taut hw loadcell tare|calibrate ... --out` and pass both files:
#   taut base --ros-args -r __ns:=/base_1 --params-file base_1.yaml \
#     --params-file base_1_loadcell.yaml
# Start with the EE at the home pose and the cables taut: the winches count
# from where they are at start (their zero is home_pose's paid-out length).
/**:
  ros__parameters:
    robot: /etc/taut/robots/mcdpr_4base_8cable.yaml
    home_pose: [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
    cable_ea: 1000.0
    hardware: dynamixel
    dynamixel:
      # A stable name from the udev rule (README "Run on real hardware").
      port: /dev/taut-dxl
      baud: 1000000
      # One id per winch, in the base's cable order (the robot file's).
      ids: [1, 2]
      model: XM430-W350
      # extended_position: multi-turn position control;
      # current_based_position: the same with a current limit (XM only).
      mode: extended_position
      # +1 where paying out turns the drum in the positive direction.
      signs: [1.0, 1.0]
      # A servo reporting a hardware error at start stops the node; true
      # reboots it once (only once you know why it tripped).
      reboot_on_error: false
      # Per servo, the longest answer [s].
      timeout: 0.01
      # The bus is lost (the base stops) once the servos have not answered
      # for this long [s]; shorter silences skip those periods' state.
      lost_after: 0.1
      # false: the servos keep their torque at exit (the EE hangs on its
      # cables while they have power).
      torque_off_at_exit: false
    loadcell:
      port: /dev/taut-loadcell
      baud: 115200
      # Written by `taut hw loadcell tare|calibrate` (a file of its own).
      offset: [0.0, 0.0]
      gain: [1.0, 1.0]
    safety:
      # Out of [T_min, T_max] for this long stops the base and the fleet [s].
      trip_time: 0.2
      tension_trips: true
      # The base's tilt past this (IMU) stops it [rad].
      tilt_limit: 0.26
