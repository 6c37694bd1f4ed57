# Laboratory drive system of the imitated coal pulverizer (Szolc et al.),
# "nominal" layout: driving motor on the left (x = 0), electric brake
# (the imitated working tool) on the right, both MR dampers next to the motor.
#
# THE IDENTIFIED SET (issue 12, docs/identification.md).  The paper prints
# the nameplate, f1 = 42.6 Hz, f3 = 296.4 Hz, the line's inertia 0.215 kg m^2,
# the motor and load figures, the uncontrolled peaks "almost 15-20" Mn and
# the FFT remark; no geometry, no damping, no f2, no ring inertia.  Every
# value below is tagged:
#   [paper]       printed in the paper;
#   [fitted]      calibration: f1, f3 and J exact (identification.calibrate);
#   [identified]  fitted to a paper datum that is not the controlled
#                 reduction (`mrdrive identify`, which writes these values);
#   [prior]       no datum identifies it; a physical prior, with its bound;
#   [assumed]     no source gives it; the bound and the argument are given.
# The earlier assumed set is `nominal_assumed.yaml` (compare with
# `mrdrive compare --rig nominal_assumed`).
#
# Geometry [assumed]: a plausible laboratory rig, a ~4 kW 4-pole
# servo-asynchronous motor (rotor about 0.016 kg m^2; catalogue range for
# 4 kW 4-pole motors 0.01-0.02), steel shafts of 18-40 mm, two multi-disk
# couplings with built-in torque meters, an electro-magnetic overload
# coupling between the two heavy inertial disks, an electric brake (rotor
# about 0.02 kg m^2).  Bound: any geometry that keeps f1, f2, f3 and J (the
# calibration and the identification hold them exactly) gives the same
# first three modes' frequencies; what the geometry still moves (mode shapes
# at the named segments, f4 and above) is not varied (docs/identification.md).
#
# Units: SI everywhere (m, Pa, kg/m^3, m^4, s, kg m^2, N m/rad, N m s/rad).
description: >-
  Laboratory drive system (nominal): motor - coupling 1 - MR dampers -
  inertial disk 1 - overload coupling - inertial disk 2 - coupling 2 - brake.
layout: nominal
# Nameplate [paper] (the one source for motor, load, estimator and controller):
rated_torque_nm: 21.5          # Mn of the paper
rated_speed_rpm: 1680.0        # nominal operating speed of the paper
supply_hz: 60.0                # supply frequency (the paper's 60 Hz torque component)
pole_pairs: 2                  # 1800 rpm synchronous at 60 Hz

# Material of every shaft unless an element overrides it: quenched and
# tempered steel 42CrMo4 [assumed; the paper names no steel]: G = 80 GPa,
# rho = 7850 kg/m^3 (steel: G 79-82 GPa).
# tau_s [prior]: Voigt retardation time (eq. 1; zeta_m = tau omega_m / 2):
#   steel material loss factor eta = tau omega = 5e-4 at f3 (quenched and
#   tempered steel 1e-4 .. 1e-3), tau = 2.68e-7 s; bound 0 .. 1e-6 s (eta <=
#   0.19 % at f3).  It adds only 0.006 / 0.005 / 0.009 % to zeta1..3: the
#   line damping is in the couplings.
# c_nms_rad_m [assumed]: external (absolute) damping by air and bearings,
#   N m s/rad per m; bound 0 .. 1e-2 (adds at most 0.02 % to zeta1).
shaft_defaults:
  G_pa: 80.0e+9
  density_kg_m3: 7850.0
  tau_s: 2.6848e-07
  c_nms_rad_m: 2.0e-3

# Couplings' dashpots [prior]: the peaks the paper prints do not identify
# the line damping (docs/identification.md); one loss factor eta = 2 % for
# the elastic element of every coupling, d = eta k / omega_m at the mode
# that strains the coupling most (overload coupling: mode 1, coupling 1:
# mode 2, coupling 2: mode 3).  Bound: zeta1..3 within 0.05-1 % (a steel
# line with low-loss couplings).  eta = 2 % is a metallic elastic element
# (steel disc pack, laminae or spring pack: eta about 0.5-3 %), not an
# elastomer (eta 0.1-0.2, which would give zeta1 about 5 %, outside the bound).
elements:
  # motor rotor [assumed]: shaft of 38 mm carrying the shrink-fitted rotor
  # core; its inertia (about 0.016 kg m^2) is the J_I layer (inertia only).
  - {type: shaft, name: motor_rotor, length_m: 0.22, diameter_m: 0.038, J_I_m4: 9.06e-6}
  - {type: shaft, name: motor_shaft_end, length_m: 0.08, diameter_m: 0.032}
  # multi-disk elastic coupling with built-in torque meter (motor side);
  # stiffness and hubs [assumed: a steel disc-pack coupling of this size,
  # 1e4-1e5 N m/rad]; dashpot [prior: eta 2 % at f2]
  - {type: coupling, name: coupling_1, length_m: 0.09, stiffness_nm_rad: 3.0e+4,
     damping_nms_rad: 1.431679, hub_inertia_kgm2: [0.0025, 0.0025]}
  - {type: shaft, name: shaft_a1, length_m: 0.05, diameter_m: 0.035}
  # housing (shaft-side rotor) of MR damper 1 [assumed]; its free ring is in `dampers`
  - {type: disk, name: damper_1_housing, inertia_kgm2: 0.003}
  # shaft between the MR dampers: diameter [identified] = the f2 knob,
  # f2 = 66.7 Hz from the uncontrolled peaks and the FFT remark (mode 2 has
  # "the relatively great modal displacement gradient at this part")
  - {type: shaft, name: shaft_between_dampers, length_m: 0.25, diameter_m: 0.01786616}
  - {type: disk, name: damper_2_housing, inertia_kgm2: 0.003}
  - {type: shaft, name: shaft_a2, length_m: 0.06, diameter_m: 0.035}
  # left-hand heavy inertial disk (adjustable) [fitted with f2: f1, f3, J exact]
  - {type: disk, name: inertial_disk_1, inertia_kgm2: 0.07821591}
  - {type: shaft, name: shaft_b, length_m: 0.12, diameter_m: 0.030}
  # electro-magnetic overload coupling with a metallic elastic element (the
  # softest part of the line); stiffness [fitted with f2], dashpot [prior:
  # eta 2 % at f1; zeta1 within 0.05-1 % means eta <= 2.8 %]
  - {type: coupling, name: overload_coupling, length_m: 0.10, stiffness_nm_rad: 5245.627,
     damping_nms_rad: 0.3919565, hub_inertia_kgm2: [0.003, 0.003]}
  - {type: shaft, name: shaft_c, length_m: 0.12, diameter_m: 0.030}
  # right-hand heavy inertial disk (adjustable) [fitted with f2]
  - {type: disk, name: inertial_disk_2, inertia_kgm2: 0.07821591}
  - {type: shaft, name: shaft_d, length_m: 0.06, diameter_m: 0.040}
  # multi-disk elastic coupling with built-in torque meter (brake side);
  # stiffness [fitted with f2], dashpot [prior: eta 2 % at f3]
  - {type: coupling, name: coupling_2, length_m: 0.09, stiffness_nm_rad: 202603.3,
     damping_nms_rad: 2.175797, hub_inertia_kgm2: [0.0025, 0.0025]}
  - {type: shaft, name: brake_input_shaft, length_m: 0.08, diameter_m: 0.035}
  # electric brake rotor (the imitated working tool) [assumed], inertia in
  # the J_I layer (about 0.02 kg m^2)
  - {type: shaft, name: brake_rotor, length_m: 0.18, diameter_m: 0.040, J_I_m4: 1.39e-5}

# Elements over which the torques are uniformly distributed (element names)
# [paper: "uniformly distributed along the mechanical model elements
# representing the machine working tool and the motor rotor"].
# In the `reverse` layout the two are exchanged.
motor_segment: motor_rotor
tool_segment: brake_rotor

# MR rotary dampers with freely rotating inertia rings (eqs. 6, 7).
# ring_inertia_kgm2 [identified: the bound binds]: each ring at most 0.02
#   kg m^2 (issue 12), the passive-optimum run-up at most 20 % longer than
#   without rings (the paper's "slight run-up retardation": +9.7 % nominal,
#   +17.6 % reverse at 0.02, `mrdrive predict`), so the 0.02 cap binds.  A
#   drum that delivers the torque the laws ask at 0.02 (at most 92 N m on one
#   damper, nominal semi-active; `mrdrive predict`) weighs about that much:
#   drum-type MR damper, the free ring is the outer steel drum, the inner
#   rotor on the shaft carries the coil; gap radius R = 82.5 mm, 1 mm MR gap,
#   two poles over an active length of 36 mm, 9.0 mm drum wall (the flux
#   return at 1.4 T for 0.7 T in the gap), 6 mm end web; Bingham yield torque
#   2 pi R^2 L tau_y = 92 N m with a 60 kPa fluid (LORD: iron-particle MR
#   fluids reach 50-100 kPa at 150-250 kA/m); its own drum is 0.0208 kg m^2
#   (3.2 kg), the cap (a 50 kPa fluid: 0.027; 80 kPa: 0.013, so the design
#   agrees with the cap but does not pin J; `identification.unknowns.lightest_drum`).
# k_min [assumed]: off-state viscosity of the MR fluid, 0.02 N m s/rad (the
#   drum above: 2 pi R^3 L eta_0 / h = 0.013 for eta_0 = 0.1 Pa s).
# k_max [assumed]: 10 N m s/rad, above the Lanchester optimum k ~ J omega_m
#   of modes 1 and 2 at J = 0.02 (bound 5-20 in the tornado).  The drum
#   holds the viscous law k dOmega only while k dOmega <= 92 N m, i.e. at
#   k_max up to a slip of 9.2 rad/s; the plant has no torque limit (the runs
#   stay within 92 N m because the laws use a lower k at the larger slips;
#   docs/identification.md).
# lag_s [paper]: coil/fluid lag 5 ms ("control delays reaching few
#   milliseconds only"); yield_torque_nm: the model is purely viscous (0).
dampers:
  - {name: damper_1, at: damper_1_housing, ring_inertia_kgm2: 0.02,
     k_min: 0.02, k_max: 10.0, lag_s: 0.005, yield_torque_nm: 0.0}
  - {name: damper_2, at: damper_2_housing, ring_inertia_kgm2: 0.02,
     k_min: 0.02, k_max: 10.0, lag_s: 0.005, yield_torque_nm: 0.0}

# Measured cross-sections besides the automatic motor (rotor mid),
# damper_1, damper_2 (damper positions) and tool (tool mid).
sensors:
  - {name: overload_coupling_left, at: shaft_b, fraction: 1.0}
  - {name: brake_input, at: brake_input_shaft, fraction: 0.5}

# Shaft cross-sections where the elastic torque G J_E dtheta/dx is reported
# [paper: Fig. 5 a-c]; positions in the shafts [assumed].
# stress_concentration [assumed]: fatigue factor Kt (shoulder 1.4, keyway
# 1.8-2.0, shrink-fit edge 1.6-1.8; Peterson-type values for torsion).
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

# The tool encoder's index pulse (docs/sensing.md section 5): the laboratory
# rig very likely has one [assumed; no source states it]: eq. 12's steps are
# a function of the tool's angle, so the "programmable electric brake" that
# produces them reads that angle against a fixed mark of its shaft, and the
# incremental encoders of servo drives carry one index pulse per revolution.
# It is NOT switched on in this file yet (`sensing: {tool_index: true}`):
# the graph tests compare nominal recordings, which would then carry the
# tool's sensor_angles, with unmeasured batch runs (tests/ros/test_graph.py
# fails on the shape with it; docs/sensing.md section 5). Without it mode receding plans on eq. 12's mean load all run (1.0 /
# 5.0 points lost on nominal / reverse, docs/control.md section 9.8).
# Induction-motor parameter overrides (empty: the motor model's defaults,
# fitted to the paper's figures, docs/motor.md).
motor: {}
# Retarding torque of the tool, eq. 12 [paper]: step-wise fluctuation, z = 2, k = 2.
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
