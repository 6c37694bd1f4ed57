# Measured (or simulated) state of the drive train at one instant.
# All quantities in SI units. Published by the plant (or the real rig's driver).

std_msgs/Header header               # stamp = plant/rig time of this state; frame_id = the rig name

# Measured shaft cross-sections (e.g. "motor", "damper_1", "damper_2", "tool").
string[] sensor_names
float64[] sensor_speeds              # absolute angular speed of each cross-section [rad/s]

# Freely rotating inertia rings of the MR dampers, one per damper.
string[] damper_names
float64[] ring_speeds                # absolute angular speed of each ring [rad/s]
float64[] damper_torques             # torque of each damper on the shaft, eq. 6 [N*m]
float64[] k_effective                # damping coefficient k_j in effect (after actuator lag) [N*m*s/rad]

# Named shaft segments (at least "between_dampers", "overload_coupling", "brake_input").
string[] segment_names
float64[] segment_torques            # elastic torque transmitted by each segment [N*m]

float64 motor_torque                 # motor electromagnetic torque T_e, eq. 11 [N*m]
float64 retarding_torque             # tool (brake) retarding torque M_r, eq. 12 [N*m]
float64[] motor_currents             # stator currents i_alpha, i_beta [A] (empty if not measured)

# Not measured (real sensing, a rig's DAQ): an array field is empty, a scalar
# field (motor_torque, retarding_torque) is NaN.

# Optional fields (empty when the source does not measure them; a recording
# made before they existed reads them as not measured):
float64[] coil_currents              # [A], one per damper; empty unless the actuator is current-driven
float64[] sensor_angles              # [rad] encoder angle of each sensor_names entry, unwrapped (counted from the standstill at the start; the tool's with an index pulse: from the index mark, NaN before it is passed); empty if not measured
