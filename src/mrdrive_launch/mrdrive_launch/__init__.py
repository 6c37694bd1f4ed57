"""mrdrive_launch: start, supervise and stop the mrdrive node graph, launch-free.

``supervisor`` (start installed executables as ``ros2 run`` does, watch,
stop), ``graph`` (one recorded run: recorder, estimator, controller, plant),
``matrix`` (a matrix of runs, several at a time, each on a ROS domain of its
own; SIGINT / SIGTERM / SIGHUP stop every graph), ``domains`` (free ROS
domain ids, claimed by a lock file).  Used by `mrdrive run`, bench/ and the
integration tests.
"""
__version__ = "0.2.0"
