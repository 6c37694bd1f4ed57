# Commanded damping coefficients of the MR rotary dampers.

# Control modes (the values of `mode`)
string MODE_OFF="off"                  # the paper's uncontrolled rig: k = 0 exactly, rings decoupled
string MODE_PASSIVE="passive"          # the constant eq. 10 optimum
string MODE_SEMI_ACTIVE="semi-active"  # eq. 9 solved for every spectrum
string MODE_FEEDBACK="feedback"        # state feedback of the measured speeds of every drive_state
string MODE_RECEDING="receding"        # the receding-horizon law of the control registry (docs/control.md 9.8)
string MODE_PLUGIN="plugin"            # a plug-in law (the controller's parameter law, docs/control.md)

std_msgs/Header header               # stamp = time the command was computed; frame_id = the rig name
builtin_interfaces/Time state_stamp  # header.stamp of the DriveState this command answers (loop latency)

string[] damper_names                # one entry per damper, same order as k (may be empty)
float64[] k                          # commanded damping coefficient k_j [N*m*s/rad], finite, within [0, k_max];
                                     # values below the device's off-state k_min are applied as k_min;
                                     # with mode MODE_OFF the dampers are off (k = 0 exactly) whatever k says
string mode                          # control mode: MODE_OFF, MODE_PASSIVE, MODE_SEMI_ACTIVE, MODE_FEEDBACK, MODE_RECEDING or MODE_PLUGIN
float64 planned_delay_s              # the delay [s] after state_stamp the law planned k for (0: none; a law that
                                     # plans for its own latency, e.g. mode receding's lead_s or delay_s); finite, >= 0.
                                     # The device judges the command's age from state_stamp + planned_delay_s,
                                     # the delay counted up to its max_planned_delay_s; with timed_commands (default)
                                     # a command arriving earlier is held and applied from then (docs/topic-contract.md)
