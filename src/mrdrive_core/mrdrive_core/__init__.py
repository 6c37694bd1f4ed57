"""mrdrive_core: the ROS-free physics and numerics of the mrdrive rig emulator.

The sub-packages are the stages of the pipeline, in the order the data flows
(docs/architecture.md):

    rigs        the rig files (YAML data): nominal and reverse layouts
    model       rig loading/validation -> the torsional line (hybrid, eq. 3/8; FEM, eq. 5)
    plant       motor (eq. 11), load (eq. 12), MR dampers (eqs. 6-7), the integrator
    io          the one output schema (channels of a state), MCAP logs and their reader
    control     FRFs, the excitation estimate, the laws (eq. 9, eq. 10), controllers
    analysis    measures on recorded histories (quasi-static/dynamic torque, RMS), fatigue
    optimal     the offline limit (the best k(t)) and the receding-horizon law (mode receding)
    experiments closed-loop batch runs, compare, sweep, gap, fatigue runs, the report
    examples    example control laws of the plug-in protocol (control.plugin)

Import rules (tests/core/test_architecture.py enforces them): nothing here
imports rclpy; ``model`` imports only ``model``; ``io`` only ``model`` and
``io``; ``plant`` only ``model``, ``io`` and ``plant``; ``control`` and
``analysis`` never ``plant``, ``optimal`` or ``experiments``; ``optimal``
never ``experiments``; ``experiments`` may import everything but ``envs``;
and no module imports, directly or through others, one that imports it
back.
"""
