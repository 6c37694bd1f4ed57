# Default parameters of the estimator and controller nodes
# (`--ros-args --params-file controller.yaml`; see docs/nodes.md).
estimator:
  ros__parameters:
    use_sim_time: true        # the simulated plant publishes /clock
    rig: nominal
    decimation: 1             # one spectrum per state
controller:
  ros__parameters:
    use_sim_time: true
    rig: nominal
    mode: semi-active         # off | passive | semi-active (changeable while running)
