# Result of the initial-pose self-calibration [UACDPR Eqs. 13-17].
std_msgs/Header header          # stamp: t0, the initial sample; frame: the robot's inertial frame
string method                   # tlse | lse | unified
string euler                    # xyz | zyx: how zeta0's angles compose
float64[6] zeta0                # x, y, z [m], roll, pitch, yaw [rad]
float64[] l0                    # initial cable lengths [m]
float64[] sigma0                # initial swivel angles [rad]
float64 chi0                    # initial yaw [rad]
uint32 samples_used             # k: measurement samples and the initial one
float64 residual_rms_tension    # [N]; NaN without tension residuals (lse)
float64 residual_rms_length     # [m]
float64 residual_rms_swivel     # [rad]
float64 residual_rms_euler      # [rad]
float64 cost                    # 1/2 F^T W F at the solution
float64 solve_time              # [s]
