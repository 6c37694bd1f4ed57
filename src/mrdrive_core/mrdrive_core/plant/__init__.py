"""Stage 2, the plant: the coupled time-domain emulation of the rig.

``motor`` (two-axis induction motor, eq. 11; its steady state in
``motor_steady``, a rigid-rotor run-up in ``motor_runup``), ``load`` (the
tool, eq. 12), ``dampers`` (MR rotary dampers with free rings, eqs. 6-7),
``_kernels`` (the compiled RK4) and ``plant`` (``Plant``: reset / advance /
sample; ``simulate``).  Imports ``model`` and ``io`` (the output schema),
never ``control``.
"""
