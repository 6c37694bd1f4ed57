"""The current-driven MR actuator (issue 21): a drum MR damper with a coil.

The paper's actuator is the ideal viscous damper of eq. 6, M = -k dOmega
with the commanded k (``dampers.model: viscous``, the default).  A real MR
rotary damper takes a coil current instead (``dampers.model: bingham``):

    fluid       tau_y(H) = C 271700 phi^1.5239 tanh(6.33e-6 H)       [Pa, H in A/m]
                B(H)     = 1.91 phi^1.133 (1 - exp(-10.97 mu0 H)) + mu0 H   [T]
    gap field   H(I)     = f N I / (2 h)       (Ampere over the two gaps in series)
    yield       T_y(I)   = 2 pi R^2 L tau_y(H(I))                   (drum shear area x R)
    torque      M_D      = -(k_off dOmega + T_y(I) tanh(dOmega / omega_s))   (Bingham)
    zero field  k_off    = k_min (the rig file's; = 2 pi R^3 L eta_0 / h)
    coil        L_c dI/dt = V - R_c I,  V = clip(R_c i_cmd + K_a (i_cmd - I), +-V_max)

tau_y and B are J. D. Carlson's empirical fits of LORD's hydrocarbon MR
fluids ("MR fluids and devices in the real world", Int. J. Mod. Phys. B 19,
2005), phi the iron volume fraction (MRF-122EG / 132DG / 140CG: 22 / 32 /
40 vol.%, LORD's naming), C the carrier factor (1 hydrocarbon).  The drum
(R, L, h) is the identified one (``identification.unknowns.mr_drum``).  The
largest current I_max is set by the magnetic circuit: the gap field at which
the drum wall (thickness t, carrying the flux of one pole, 2 pi R (L/2) B_gap
through 2 pi R t) reaches the steel's saturation B_sat, B_gap,max = B_sat t
/ (L/2); below it the steel's reluctance is folded into f (the share of the
coil's MMF across the two gaps).  L_c is the secant inductance N B_gap A_pole
/ I at I_max (A_pole = 2 pi R L/2).  K_a, the amplifier's current-loop gain,
makes the small-signal time constant L_c / (R_c + K_a) equal the damper's
``lag_s``; ``lag_s`` = L_c/R_c gives the bare coil (K_a = 0).

Inverse model (used by the driver, ``mrdrive_driver.device.actuator``, and by
the batch plant): the current that makes the Bingham torque equal the
commanded viscous torque at the measured slip s,

    T_y(I) = (k - k_off) s / tanh(s / omega_s)      (-> (k - k_off) omega_s at s = 0)
    I      = 2 h H / (f N),  H = atanh(T_y / (2 pi R^2 L tau_sat)) / 6.33e-6,

clipped to [0, I_max] (a k that needs more than T_y(I_max) gets I_max: the
achieved torque then falls short).  The naive map is the linear one of the
viscous rigs, I = I_max (k - k_min) / (k_max - k_min).

Units: SI (A, V, Ohm, H, T, A/m, Pa, N m, rad/s, s).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .sections import MR_ACTUATOR, MR_FLUIDS

MU0 = 4e-7 * math.pi
#: Carlson's fit: tau_y = C A_TAU phi^P_TAU tanh(H_TAU H) [Pa]
A_TAU, P_TAU, H_TAU = 271700.0, 1.5239, 6.33e-6
#: Carlson's fit: B = A_B phi^P_B (1 - exp(-E_B mu0 H)) + mu0 H [T]
A_B, P_B, E_B = 1.91, 1.133, 10.97
#: columns of the kernel's parameter rows (``KernelParams.mr``)
#: (k_off [N m s/rad], T_y,sat = 2 pi R^2 L tau_sat [N m], x_per_a = 6.33e-6 H/I
#: [1/A], i_max [A], r_coil [Ohm], l_coil [H], k_amp [V/A], v_max [V], omega_s [rad/s])
MR_COLUMNS = ("k_off", "ty_sat", "x_per_a", "i_max", "r_coil", "l_coil", "k_amp",
              "v_max", "omega_s")
MR_NCOL = len(MR_COLUMNS)
#: model codes of ``KernelParams.act``
VISCOUS, BINGHAM = 0, 1


def yield_stress_pa(h_a_m, phi: float, carrier: float = 1.0):
    """Yield stress tau_y(H) [Pa] of the fluid at the field H [A/m] (Carlson)."""
    return carrier * A_TAU * phi ** P_TAU * np.tanh(H_TAU * np.abs(np.asarray(h_a_m, float)))


def flux_density_t(h_a_m, phi: float):
    """Flux density B(H) [T] in the fluid at the field H [A/m] (Carlson)."""
    h = np.asarray(h_a_m, dtype=float)
    return A_B * phi ** P_B * (1.0 - np.exp(-E_B * MU0 * h)) + MU0 * h


def field_for_flux(b_t: float, phi: float) -> float:
    """H [A/m] with B(H) = b_t (bisection; B is increasing)."""
    lo, hi = 0.0, 1e7
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if flux_density_t(mid, phi) < b_t:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class MRActuator:
    """One current-driven drum MR damper (the ``mr_actuator`` section + the
    damper's k_min, lag_s).

    fluid, phi, carrier : LORD fluid name, iron volume fraction [-], carrier
        factor [-]; radius_m, length_m, gap_m, wall_m : drum gap radius R,
        active length L, gap h, wall t [m]; turns N [-]; mmf_fraction f [-];
        wall_saturation_t [T]; r_coil [Ohm]; v_max [V]; omega_s [rad/s];
        k_off [N m s/rad] (= k_min); lag_s : small-signal current-loop time
        constant [s]; k_max [N m s/rad] (only for the naive map's scale).
    Derived: h_max [A/m], i_max [A], l_coil [H], k_amp [V/A] (properties).
    """

    fluid: str
    phi: float
    carrier: float
    radius_m: float
    length_m: float
    gap_m: float
    wall_m: float
    turns: float
    mmf_fraction: float
    wall_saturation_t: float
    r_coil: float
    v_max: float
    omega_s: float
    k_off: float
    lag_s: float
    k_max: float

    @classmethod
    def of(cls, section: dict, damper) -> "MRActuator":
        """From a validated ``mr_actuator`` mapping and a ``rig.Damper``."""
        g = lambda k: MR_ACTUATOR.get(section, k)  # noqa: E731
        fluid = g("fluid")
        return cls(fluid=fluid, phi=MR_FLUIDS[fluid], carrier=g("carrier_factor"),
                   radius_m=g("gap_radius_m"), length_m=g("active_length_m"),
                   gap_m=g("gap_m"), wall_m=g("wall_m"), turns=g("coil_turns"),
                   mmf_fraction=g("mmf_fraction"), wall_saturation_t=g("wall_saturation_t"),
                   r_coil=g("coil_resistance_ohm"), v_max=g("amplifier_voltage_v"),
                   omega_s=g("omega_s_rad_s"), k_off=float(damper.k_min),
                   lag_s=float(damper.lag_s), k_max=float(damper.k_max))

    # -- magnetic circuit -------------------------------------------------------
    @property
    def area_r(self) -> float:
        """Shear area times radius 2 pi R^2 L [m^3] (T_y = area_r tau_y)."""
        return 2.0 * math.pi * self.radius_m ** 2 * self.length_m

    @property
    def tau_sat(self) -> float:
        """Saturation yield stress of the fluid C 271700 phi^1.5239 [Pa]."""
        return self.carrier * A_TAU * self.phi ** P_TAU

    @property
    def h_per_a(self) -> float:
        """Gap field per coil ampere f N / (2 h) [A/m per A]."""
        return self.mmf_fraction * self.turns / (2.0 * self.gap_m)

    @property
    def b_gap_max(self) -> float:
        """Gap flux density at which the wall saturates, B_sat t / (L/2) [T]."""
        return self.wall_saturation_t * self.wall_m / (0.5 * self.length_m)

    @property
    def h_max(self) -> float:
        """Gap field at B_gap,max [A/m]."""
        return field_for_flux(self.b_gap_max, self.phi)

    @property
    def i_max(self) -> float:
        """Largest coil current (the wall's saturation) [A]."""
        return self.h_max / self.h_per_a

    @property
    def l_coil(self) -> float:
        """Secant inductance of the coil at I_max, N B_gap,max A_pole / I_max [H]."""
        a_pole = 2.0 * math.pi * self.radius_m * 0.5 * self.length_m
        return self.turns * self.b_gap_max * a_pole / self.i_max

    @property
    def k_amp(self) -> float:
        """Current-loop gain K_a = L_c / lag_s - R_c [V/A] (>= 0)."""
        return self.l_coil / self.lag_s - self.r_coil

    @property
    def coil_time_constant_s(self) -> float:
        """The bare coil's L_c / R_c [s]."""
        return self.l_coil / self.r_coil

    def row(self) -> np.ndarray:
        """The kernel's parameter row (``MR_COLUMNS``)."""
        return np.array([self.k_off, self.area_r * self.tau_sat, H_TAU * self.h_per_a,
                         self.i_max, self.r_coil, self.l_coil, self.k_amp, self.v_max,
                         self.omega_s])

    # -- forward model ----------------------------------------------------------
    def field(self, current_a):
        """Gap field H(I) [A/m] (|I|, the yield does not depend on its sign)."""
        return self.h_per_a * np.abs(np.asarray(current_a, dtype=float))

    def yield_torque(self, current_a):
        """T_y(I) = 2 pi R^2 L tau_y(H(I)) [N m]."""
        return self.area_r * yield_stress_pa(self.field(current_a), self.phi, self.carrier)

    @property
    def yield_torque_max(self) -> float:
        """T_y(I_max) [N m]."""
        return float(self.yield_torque(self.i_max))

    def torque(self, current_a, slip):
        """Torque on the shaft M_D [N m] at coil current I [A] and slip
        dOmega = shaft - ring [rad/s]: -(k_off s + T_y(I) tanh(s / omega_s))."""
        s = np.asarray(slip, dtype=float)
        return -(self.k_off * s + self.yield_torque(current_a) * np.tanh(s / self.omega_s))

    def voltage(self, i_cmd, current_a):
        """Amplifier output V [V] = clip(R i_cmd + K_a (i_cmd - I), +-V_max)."""
        v = self.r_coil * i_cmd + self.k_amp * (np.asarray(i_cmd) - current_a)
        return np.clip(v, -self.v_max, self.v_max)

    def current_rate(self, i_cmd, current_a):
        """dI/dt [A/s] = (V - R_c I) / L_c."""
        return (self.voltage(i_cmd, current_a) - self.r_coil * current_a) / self.l_coil

    # -- inverse and naive maps -------------------------------------------------
    def current_for(self, k, slip):
        """Inverse model: coil current [A] that makes the Bingham torque equal
        -k s at the slip s [rad/s]; clipped to [0, I_max]."""
        k = np.asarray(k, dtype=float)
        s = np.abs(np.asarray(slip, dtype=float))
        x = s / self.omega_s
        # s / tanh(s / omega_s), -> omega_s at s = 0 (series below 1e-4)
        ratio = np.where(x > 1e-4, s / np.tanh(np.maximum(x, 1e-4)),
                         self.omega_s * (1.0 + x * x / 3.0))
        ty = np.maximum(k - self.k_off, 0.0) * ratio
        u = np.clip(ty / (self.area_r * self.tau_sat), 0.0,
                    math.tanh(H_TAU * self.h_max))
        h = np.arctanh(u) / H_TAU
        return np.clip(h / self.h_per_a, 0.0, self.i_max)

    def naive_current(self, k):
        """Naive constant map [A]: I_max (k - k_off) / (k_max - k_off), clipped."""
        k = np.asarray(k, dtype=float)
        return np.clip(self.i_max * (k - self.k_off) / (self.k_max - self.k_off),
                       0.0, self.i_max)

    def k_equivalent(self, current_a, slip):
        """The viscous coefficient with the same torque, -M_D / s [N m s/rad]
        (k_off + T_y/omega_s at s = 0)."""
        s = np.asarray(slip, dtype=float)
        x = s / self.omega_s
        th = np.where(np.abs(x) > 1e-4, np.tanh(x) / np.where(np.abs(x) > 1e-4, s, 1.0),
                      (1.0 - x * x / 3.0) / self.omega_s)
        return self.k_off + self.yield_torque(current_a) * th


def coil_step_response(t, i_final, r_coil, l_coil, v_max):
    """Closed form of the bare coil (K_a = 0) after a step of the command to
    ``i_final`` [A] from 0 A: I(t) = (V / R) (1 - exp(-t R / L)) with
    V = min(R i_final, V_max) (the amplifier's voltage limit) [A]."""
    t = np.asarray(t, dtype=float)
    v = min(r_coil * i_final, v_max)
    return v / r_coil * (1.0 - np.exp(-t * r_coil / l_coil))


def actuators_of(rig) -> tuple:
    """One ``MRActuator`` (or None for a viscous damper) per damper of a Rig."""
    sec = getattr(rig, "mr_actuator", {}) or {}
    return tuple(MRActuator.of(sec, d) if getattr(d, "model", "viscous") == "bingham"
                 else None for d in rig.dampers)


def set_points(k, slip, k0, k1, i_max, actuators, naive: bool = False) -> np.ndarray:
    """Coil set-points [A] of the commanded k [N m s/rad] per damper: the one
    k -> current decision of every backend (the driver's ``CurrentMap``, the
    batch core's run with real sensing, ``model.sensing``).

    Linear I = i_max (k - k0) / (k1 - k0) clipped to [0, i_max] for a damper
    without an actuator (None), with ``naive`` or where the measured slip
    [rad/s] is not finite (no encoder at the damper or its ring); else the
    inverse model ``MRActuator.current_for`` of k clipped to [k_off, k1] at
    the slip.  k0, k1, i_max : (n,) [N m s/rad], [A]; actuators : (n,) None
    or MRActuator; slip : (n,) or None."""
    k = np.asarray(k, dtype=float).reshape(-1)
    lin = np.clip(i_max * (k - k0) / (k1 - k0), 0.0, i_max)
    if naive or not any(a is not None for a in actuators):
        return lin
    s = (np.full(k.shape, np.nan) if slip is None
         else np.asarray(slip, dtype=float).reshape(-1))
    out = lin.copy()
    for d, a in enumerate(actuators):
        if a is not None and np.isfinite(s[d]):
            kd = min(max(k[d], a.k_off), k1[d])
            out[d] = float(a.current_for(kd, s[d]))
    return out
