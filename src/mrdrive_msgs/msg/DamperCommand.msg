# Commanded damping coefficients of the MR rotary dampers.

std_msgs/Header header               # stamp = time the command was computed
builtin_interfaces/Time state_stamp  # header.stamp of the DriveState this command answers (loop latency)

string[] damper_names                # one entry per damper, same order as k
float64[] k                          # commanded damping coefficient k_j [N*m*s/rad], within [k_min, k_max]
string mode                          # control mode: "off", "passive" or "semi-active"
