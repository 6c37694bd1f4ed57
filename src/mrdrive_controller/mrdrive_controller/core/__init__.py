"""ROS-free control library of the mrdrive rig (never imports rclpy).

Modules
-------
frf : FRF_e(f, k), FRF_r(f, k) of the damped line, rings included, and their
    (k1, k2) tables.
estimator : excitation spectra omega_e(f, t), omega_r(f, t) from measured
    speeds only.
control : semi-active law (eq. 9) and passive optimum (eq. 10).
closed_loop : controllers for the plant core and batch comparison runs.
sweep : sensitivity of the response to the damper coefficients.
gap : measurements behind docs/control.md section 7 (ring-damper authority,
    constant-k sweeps, spectral shares).
"""
