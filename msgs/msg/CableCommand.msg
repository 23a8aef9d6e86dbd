# Command from the master to one mobile base for its cables [HTLCA
# Sect. 2.3-2.4]: absolute target lengths L_C, the TDA's target tensions
# T_TDA and the control time t_c within which the base must reach L_C.
# Arrays are in the order of `names`, one entry per cable of the base.
std_msgs/Header header
uint64 sequence
string[] names
float64[] target_lengths    # [m]
float64[] target_tensions   # [N]
builtin_interfaces/Duration control_time
# Bases that follow a path drive it from this time on (the master sets it
# once the cables are pretensioned); zero: not yet, hold.
builtin_interfaces/Time drive_from
# A base on a path: where the master had it for these lengths, at their due
# time (x [m], y [m], yaw [rad], world frame), and each length's gradient
# there (dL/dx, dL/dy, dL/dyaw per cable, in the order of `names`). A base
# that stands elsewhere then (its drive blocked, or off the prediction)
# moves its targets by the difference. Both empty: none (a parked base).
float64[] base_pose
float64[] length_gradient
