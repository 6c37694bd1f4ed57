# The nominal rig (nominal.yaml) seen through the laboratory rig's real
# instruments (issue 21, item 4; docs/sensing.md): the controller and the
# recording get encoder speeds and the two torque meters only.
# `mrdrive compare --rig nominal_sensed` measures every law with it; the
# paper's measure is taken from the plant's exact segment torques, which a
# rig does not record (docs/sensing.md, "What a rig's log cannot give").
#
# Which cross-sections the rig can instrument (paper section 2) and why:
#   motor [paper + assumed]: a "servo-asynchronous motor" carries its own
#     shaft encoder; the eq. 9 law needs the motor's slip, "determined from
#     measurements of the rotational velocities of the appropriate drive
#     system shaft cross-sections";
#   tool [paper + assumed]: the "programmable electric brake" controls its
#     torque against its speed, so it measures that speed; eq. 12's retarding
#     lines need the tool speed;
#   damper_1, damper_2 and their rings [assumed]: the dampers' shaft-side
#     housings and the free inertial rings are the outer rotating parts, an
#     encoder ring fits on each; the slip across a damper is what its torque
#     (eq. 6) and the inverse coil model act on, and the feedback law reads it;
#   torque meters [paper]: "two multi-disk elastic couplings with built-in
#     torque-meters": coupling_1 (motor side) and coupling_2 (brake side);
#   not instrumented: the cross-sections overload_coupling_left and
#     brake_input (the emulator's extra observation points: the paper names
#     no sensor there) and the three named shaft segments (between_dampers,
#     overload_coupling, brake_input: the paper computes their torques from
#     the model; a rig measures the couplings' meters only).
#
# encoder_lines [assumed]: 2048 lines per revolution, x4 quadrature (8192
#   counts); bound 1024-8192 (the catalogue range of servo-motor incremental
#   encoders).  Differenced over the 1 ms control period its speed step is
#   2 pi / (8192 x 1 ms) = 0.767 rad/s (1024 lines: 1.53; 8192: 0.19).  The
#   feedback observer's assumed noise (control.feedback, meas_sigma 0.886
#   rad/s: 2048 counts) is that of the coarse end of the bound.
# torque_noise_nm [assumed]: 0.05 N m (1 sigma), bound 0.01-0.5 N m: 0.002-
#   0.1 % of a meter range of about 500 N m, sized for the uncontrolled peaks
#   of 15-20 Mn.  No law reads the meters, so the bound moves none of the
#   reductions; it sets how well a log identifies the line (identify --from).
# torque_bandwidth_hz [assumed]: 1000 Hz, bound 500-5000 Hz (strain-gauge
#   torque flanges with telemetry); f3 = 296 Hz lies inside it.
# seed: the noise generator's seed (the same seed, the same readings).
extends: nominal
name: nominal_sensed
sensing:
  model: rig
  encoder_lines: 2048
  encoders: [motor, damper_1, damper_2, tool]
  torque_meters: [coupling_1, coupling_2]
  torque_noise_nm: 0.05
  torque_bandwidth_hz: 1000.0
  seed: 0
