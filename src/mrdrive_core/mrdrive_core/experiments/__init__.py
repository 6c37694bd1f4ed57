"""Experiments: everything that runs the pipeline end to end, offline.

``closed_loop`` (batch closed-loop runs and ``compare``), ``identification``
(every parameter fit: the line to natural frequencies, the rig's unknowns,
the motor to its figures), ``sweep`` (constant-k grids on a process pool or
Dask), ``gap`` (why the reduction differs from the paper's), ``fatigue``
(fatigue of simulated or recorded runs), ``report`` (the main job's report
from recordings), ``figures`` (the paper-like plots).  May import every
stage.
"""
