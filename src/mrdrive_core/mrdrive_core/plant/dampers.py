"""MR rotary dampers with free inertial rings (paper eqs. 6-7).

Each damper j couples the shaft cross-section at ``x_j`` to a freely
rotating inertial ring of polar moment of inertia ``J_j`` through a
magneto-rheological fluid film of adjustable damping coefficient ``k_j(t)``:

    M_j^D = -k_j (omega_shaft(x_j) - Omega_j) - T_y,j(k_j) sgn(omega_shaft - Omega_j)   (eq. 6)
    J_j dOmega_j/dt = -M_j^D                                                          (eq. 7)

``M_j^D`` is the torque the damper applies to the shaft [N m]; the ring
feels the reaction.  The optional Bingham yield torque ``T_y`` scales with
the field, i.e. with ``k_j / k_max`` (no field: no yield stress), and its
sign function is regularised over ``omega_eps`` [rad/s] so that the
equations stay smooth for the fixed-step integrator.

The actuator (coil current and fluid response) is a first-order lag between
the commanded and the effective coefficient:

    dk_eff/dt = (k_cmd - k_eff) / lag_s.

"Off" is k = 0 exactly (the paper's uncontrolled rig: rings decoupled),
independent of the device's k_min; the plant handles that case, ``clip``
is for the commanded values of a running controller.

Units: k in N m s/rad, inertia in kg m^2, torque in N m, lag in s.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: default regularisation speed of the Bingham sign function [rad/s]
OMEGA_EPS_DEFAULT = 0.05


@dataclass(frozen=True)
class DamperBank:
    """The MR rotary dampers of one rig as arrays (one entry per damper).

    Attributes
    ----------
    names : tuple of str, (n_dampers,)
    x_m : (n_dampers,) axial positions [m].
    ring_inertia : (n_dampers,) ring polar mass moment of inertia [kg m^2].
    k_min, k_max : (n_dampers,) device range of the damping coefficient
        [N m s/rad] (field off / saturated field).
    lag_s : (n_dampers,) first-order actuator time constant [s] (0: none).
    yield_torque : (n_dampers,) Bingham yield torque at k_max [N m].
    omega_eps : regularisation speed of the yield-torque sign [rad/s].
    actuators : per damper None (viscous, eq. 6) or the ``actuator.MRActuator``
        of a current-driven (bingham) damper; () = all viscous.
    """

    names: tuple
    x_m: np.ndarray
    ring_inertia: np.ndarray
    k_min: np.ndarray
    k_max: np.ndarray
    lag_s: np.ndarray
    yield_torque: np.ndarray
    omega_eps: float = OMEGA_EPS_DEFAULT
    actuators: tuple = ()

    @property
    def n(self) -> int:
        """Number of dampers."""
        return len(self.names)

    @property
    def bingham(self) -> np.ndarray:
        """(n,) bool: the current-driven (bingham) dampers."""
        acts = self.actuators or (None,) * self.n
        return np.array([a is not None for a in acts], dtype=bool)

    @classmethod
    def from_rig(cls, rig, omega_eps: float = OMEGA_EPS_DEFAULT) -> "DamperBank":
        """Build the bank from ``rig.dampers`` (tuple of ``rig.Damper``) and,
        for its bingham dampers, the rig's ``mr_actuator`` section."""
        from dataclasses import replace
        from ..model.actuator import actuators_of
        bank = cls.from_dampers(rig.dampers, omega_eps=omega_eps)
        acts = actuators_of(rig)
        return replace(bank, actuators=acts) if any(a is not None for a in acts) else bank

    def kernel_mr(self):
        """(act (n,) int64, mr (n, MR_NCOL) float): the kernels' actuator
        codes and the bingham dampers' parameter rows."""
        from ..model.actuator import BINGHAM, MR_NCOL
        act = np.zeros(self.n, dtype=np.int64)
        mr = np.zeros((self.n, MR_NCOL))
        for d, a in enumerate(self.actuators or ()):
            if a is not None:
                act[d] = BINGHAM
                mr[d] = a.row()
        return act, mr

    def slope_max(self) -> np.ndarray:
        """(n,) largest torque slope dM/dslip [N m s/rad]: k_max (+ the yield
        torque over its smoothing speed); a bingham damper k_off + T_y,max /
        omega_s."""
        kd = self.k_max + self.yield_torque / self.omega_eps
        for d, a in enumerate(self.actuators or ()):
            if a is not None:
                kd[d] = a.k_off + a.yield_torque_max / a.omega_s
        return kd

    @classmethod
    def from_dampers(cls, dampers, omega_eps: float = OMEGA_EPS_DEFAULT) -> "DamperBank":
        """Build the bank from a sequence of objects with the ``Damper`` fields."""
        dampers = tuple(dampers)

        def arr(attr):
            return np.array([float(getattr(d, attr)) for d in dampers], dtype=float)

        bank = cls(
            names=tuple(str(d.name) for d in dampers),
            x_m=arr("x_m"),
            ring_inertia=arr("ring_inertia_kgm2"),
            k_min=arr("k_min"),
            k_max=arr("k_max"),
            lag_s=arr("lag_s"),
            yield_torque=np.array([float(getattr(d, "yield_torque_nm", 0.0) or 0.0)
                                   for d in dampers], dtype=float),
            omega_eps=float(omega_eps),
        )
        bank.validate()
        return bank

    def validate(self) -> None:
        """Raise ValueError on unphysical parameters."""
        if np.any(self.ring_inertia <= 0):
            raise ValueError("ring inertia must be > 0 kg m^2")
        if np.any(self.k_min < 0) or np.any(self.k_max < self.k_min):
            raise ValueError("need 0 <= k_min <= k_max [N m s/rad]")
        if np.any(self.lag_s < 0):
            raise ValueError("actuator lag must be >= 0 s")
        if np.any(self.yield_torque < 0):
            raise ValueError("yield torque must be >= 0 N m")
        if self.omega_eps <= 0:
            raise ValueError("omega_eps must be > 0 rad/s")

    def clip(self, k_cmd, out=None) -> np.ndarray:
        """Commanded coefficients limited to the device range, shape (n,);
        ``out``: a (n,) float array to write them into (returned)."""
        k = np.asarray(k_cmd, dtype=float)
        if k.shape != (self.n,):
            k = np.broadcast_to(k, (self.n,))
        # = np.clip(k, k_min, k_max) (NaN stays NaN), without its wrapper's cost
        if out is None:
            return np.minimum(np.maximum(k, self.k_min), self.k_max)
        np.maximum(k, self.k_min, out=out)
        return np.minimum(out, self.k_max, out=out)

    def as_arrays(self):
        """(ring_inertia, lag_s, yield_torque, k_max) as contiguous float arrays."""
        return (np.ascontiguousarray(self.ring_inertia),
                np.ascontiguousarray(self.lag_s),
                np.ascontiguousarray(self.yield_torque),
                np.ascontiguousarray(self.k_max))


def damper_torque(k, rel_speed, yield_torque=0.0, k_max=1.0,
                  omega_eps=OMEGA_EPS_DEFAULT):
    """Torque the damper applies to the shaft, eq. 6 (+ Bingham term) [N m].

    Parameters
    ----------
    k : damping coefficient(s) [N m s/rad], scalar or (n,).
    rel_speed : shaft speed at x_j minus ring speed [rad/s].
    yield_torque : Bingham yield torque at ``k_max`` [N m]; scaled by k/k_max.
    k_max : device maximum [N m s/rad] (only used to scale the yield torque).
    omega_eps : regularisation speed of the sign function [rad/s].
    """
    k = np.asarray(k, dtype=float)
    d = np.asarray(rel_speed, dtype=float)
    ty = np.asarray(yield_torque, dtype=float) * np.where(
        np.asarray(k_max) > 0, k / np.where(np.asarray(k_max) > 0, k_max, 1.0), 0.0)
    return -(k * d + ty * np.tanh(d / omega_eps))


def lag_step_response(t, lag_s):
    """Closed-form unit-step response of the actuator lag, 1 - exp(-t/lag)."""
    t = np.asarray(t, dtype=float)
    if lag_s <= 0:
        return np.ones_like(t)
    return 1.0 - np.exp(-t / lag_s)
