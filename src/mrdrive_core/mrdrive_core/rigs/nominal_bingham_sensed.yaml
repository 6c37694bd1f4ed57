# nominal_bingham.yaml seen through the laboratory rig's real instruments (issue 21,
# item 4): the sensing section of nominal_sensed.yaml, where every value is
# argued (cross-sections instrumented, encoder lines, torque-meter noise and
# bandwidth, each [assumed] with its bound); docs/sensing.md.
extends: nominal_bingham
name: nominal_bingham_sensed
sensing:
  model: rig
  encoder_lines: 2048
  encoders: [motor, damper_1, damper_2, tool]
  torque_meters: [coupling_1, coupling_2]
  torque_noise_nm: 0.05
  torque_bandwidth_hz: 1000.0
  seed: 0
