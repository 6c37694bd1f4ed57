# THE EARLIER ASSUMED SET (kept for comparison: `mrdrive compare --rig
# nominal_assumed`).  This is the nominal rig as it was before the
# identification of issue 12 (docs/identification.md): line damping, f2
# (124 Hz) and ring inertia (0.0107 kg m^2) set by assumption, not from a
# paper datum.  The default rig `nominal` holds the identified set.
#
# Laboratory drive system of the imitated coal pulverizer (Szolc et al.),
# "nominal" layout: driving motor on the left (x = 0), electric brake
# (the imitated working tool) on the right, both MR dampers next to the motor.
#
# The paper gives no geometry.  This is a plausible laboratory rig: a ~4 kW
# 4-pole servo-asynchronous motor (Mn = 21.5 N m at 1680 rpm, rotor about
# 0.016 kg m^2), steel shafts of 22-40 mm, two multi-disk elastic couplings
# with built-in torque meters, an electro-magnetic overload coupling between
# two heavy inertial disks, and an electric brake (rotor about 0.02 kg m^2).
# The values marked "fitted" were obtained with
# mrdrive_core.experiments.identification.calibrate.fit so that f1 = 42.6 Hz,
# f3 = 296.4 Hz and the total mass moment of inertia of the line is
# 0.215 kg m^2 (docs/models.md).
#
# Units: SI everywhere (m, Pa, kg/m^3, m^4, s, kg m^2, N m/rad, N m s/rad).
description: >-
  Laboratory drive system (nominal): motor - coupling 1 - MR dampers -
  inertial disk 1 - overload coupling - inertial disk 2 - coupling 2 - brake.
name: nominal_assumed
layout: nominal
# Nameplate (the one source for motor, load, estimator and controller):
rated_torque_nm: 21.5          # Mn of the paper
rated_speed_rpm: 1680.0        # nominal operating speed of the paper
supply_hz: 60.0                # supply frequency (the paper's 60 Hz torque component)
pole_pairs: 2                  # 1800 rpm synchronous at 60 Hz

# Material of every shaft unless an element overrides it: quenched and
# tempered steel (42CrMo4): G = 80 GPa, rho = 7850 kg/m^3.  tau: Voigt
# retardation time (material damping, zeta = tau*omega/2, i.e. about 0.1 %
# at 42 Hz and 0.9 % at 300 Hz); c: external (absolute) damping per unit
# length by air and bearings, N m s/rad per m.
shaft_defaults:
  G_pa: 80.0e+9
  density_kg_m3: 7850.0
  tau_s: 1.0e-5
  c_nms_rad_m: 2.0e-3

elements:
  # motor rotor: shaft of 38 mm carrying the shrink-fitted rotor core; its
  # inertia (about 0.016 kg m^2) is the J_I layer (inertia only).
  - {type: shaft, name: motor_rotor, length_m: 0.22, diameter_m: 0.038, J_I_m4: 9.06e-6}
  - {type: shaft, name: motor_shaft_end, length_m: 0.08, diameter_m: 0.032}
  # multi-disk elastic coupling with built-in torque meter (motor side)
  - {type: coupling, name: coupling_1, length_m: 0.09, stiffness_nm_rad: 3.0e+4,
     damping_nms_rad: 0.5, hub_inertia_kgm2: [0.0025, 0.0025]}
  - {type: shaft, name: shaft_a1, length_m: 0.05, diameter_m: 0.035}
  # housing (shaft-side rotor) of MR damper 1; its free ring is in `dampers`
  - {type: disk, name: damper_1_housing, inertia_kgm2: 0.003}
  - {type: shaft, name: shaft_between_dampers, length_m: 0.25, diameter_m: 0.028}
  - {type: disk, name: damper_2_housing, inertia_kgm2: 0.003}
  - {type: shaft, name: shaft_a2, length_m: 0.06, diameter_m: 0.035}
  # left-hand heavy inertial disk (adjustable: fitted)
  - {type: disk, name: inertial_disk_1, inertia_kgm2: 0.07817}
  - {type: shaft, name: shaft_b, length_m: 0.12, diameter_m: 0.030}
  # electro-magnetic overload coupling with an elastomer element (the
  # softest part of the line; stiffness fitted)
  - {type: coupling, name: overload_coupling, length_m: 0.10, stiffness_nm_rad: 4583.0,
     damping_nms_rad: 0.3, hub_inertia_kgm2: [0.003, 0.003]}
  - {type: shaft, name: shaft_c, length_m: 0.12, diameter_m: 0.030}
  # right-hand heavy inertial disk (adjustable: fitted)
  - {type: disk, name: inertial_disk_2, inertia_kgm2: 0.07817}
  - {type: shaft, name: shaft_d, length_m: 0.06, diameter_m: 0.040}
  # multi-disk elastic coupling with built-in torque meter (brake side;
  # stiffness fitted)
  - {type: coupling, name: coupling_2, length_m: 0.09, stiffness_nm_rad: 2.029e+5,
     damping_nms_rad: 0.5, hub_inertia_kgm2: [0.0025, 0.0025]}
  - {type: shaft, name: brake_input_shaft, length_m: 0.08, diameter_m: 0.035}
  # electric brake rotor (the imitated working tool), inertia in the J_I layer
  - {type: shaft, name: brake_rotor, length_m: 0.18, diameter_m: 0.040, J_I_m4: 1.39e-5}

# Elements over which the torques are uniformly distributed (element names).
# In the `reverse` layout the two are exchanged.
motor_segment: motor_rotor
tool_segment: brake_rotor

# MR rotary dampers with freely rotating inertia rings (eqs. 6, 7).
# Ring: J = 0.0107 kg m^2 each, the upper end allowed for the free rings
# (together <= 10 % of the line's 0.215 kg m^2); e.g. a steel annulus
# 100/160 mm, 25 mm wide (about 2.4 kg).  An untuned viscous ring damper can
# add at most a modal damping ratio of about mu/(2(2+mu)) (Den Hartog), mu =
# sum_j J_j Theta_m(x_j)^2 / gamma_m^2 = 0.10 for modes 1 and 2 here, so the
# ring inertia is what limits the damping authority (docs/control.md, "Why
# our reduction differs from the paper's").
# k range: off-state viscosity of the MR fluid gives k_min = 0.02 N m s/rad;
# k_max = 10 N m s/rad covers the Lanchester optimum k ~ J omega_m of mode 1
# (~2.7) and mode 2 (~7.7).  At k = 10 the runs need damper torques up to
# ~35 N m, which a laboratory drum-type MR damper delivers: the Bingham
# torque 2 pi R^2 L tau_y is 24-47 N m for R = 50 mm, L = 30 mm and a yield
# stress of 50-100 kPa (typical of iron-particle MR fluids).  Coil/fluid lag
# 5 ms ("control delays reaching few milliseconds", paper); purely viscous
# (Bingham yield torque 0).
dampers:
  - {name: damper_1, at: damper_1_housing, ring_inertia_kgm2: 0.0107,
     k_min: 0.02, k_max: 10.0, lag_s: 0.005, yield_torque_nm: 0.0}
  - {name: damper_2, at: damper_2_housing, ring_inertia_kgm2: 0.0107,
     k_min: 0.02, k_max: 10.0, lag_s: 0.005, yield_torque_nm: 0.0}

# Measured cross-sections besides the automatic motor (rotor mid),
# damper_1, damper_2 (damper positions) and tool (tool mid).
sensors:
  - {name: overload_coupling_left, at: shaft_b, fraction: 1.0}
  - {name: brake_input, at: brake_input_shaft, fraction: 0.5}

# Shaft cross-sections where the elastic torque G J_E dtheta/dx is reported.
# stress_concentration: fatigue factor Kt (shoulder 1.4, keyway 1.8-2.0,
# shrink-fit edge 1.6-1.8; Peterson-type values for torsion).
segments:
  - name: between_dampers
    at: shaft_between_dampers
    fraction: 0.5
    stress_concentration: 1.4
    description: shaft between the two MR dampers (shoulders of the damper seats)
  - name: overload_coupling
    at: shaft_b
    fraction: 0.9
    stress_concentration: 1.8
    description: shaft next to the overload coupling (keyed hub seat)
  - name: brake_input
    at: brake_input_shaft
    fraction: 0.5
    stress_concentration: 1.6
    description: shaft at the input of the electric brake (the working tool)

# Induction-motor parameter overrides (empty: the motor model's defaults).
motor: {}
# Retarding torque of the tool, eq. 12: step-wise fluctuation, z = 2, k = 2.
# "reading" (default mean): mean = the clipped eq. 12 scaled to the mean
# (Mn/Omega_n) Omega_r (Mn at 1680 rpm, the paper's nominal point);
# literal = as printed (mean 1.5 (Mn/Omega_n) Omega_r).  docs/motor.md, "Load".
load: {type: step, z: 2, k: 2}
# Fatigue data of the shaft steel 42CrMo4 (1.7225), quenched and tempered:
# ultimate tensile strength Rm = 1000 MPa (EN 10083-3, QT, 16 < d <= 40 mm:
# 900-1100 MPa).  Torsional Basquin curve tau_a = tau_f' (2N)^b estimated with
# the uniform material law for steels (Baeumel & Seeger, Materials Data for
# Cyclic Loading, 1990): sigma_f' = 1.5 Rm, b = -0.087, tau_f' = sigma_f'/sqrt(3);
# endurance knee at 2e+6 cycles.
fatigue:
  material: 42CrMo4 (1.7225) quenched and tempered
  source: EN 10083-3 (Rm); Baeumel & Seeger uniform material law (Basquin)
  ultimate_tensile_strength_pa: 1.0e+9
  shear_fatigue_coefficient_pa: 8.66e+8
  basquin_exponent: -0.087
  endurance_cycles: 2.0e+6
control: {}
