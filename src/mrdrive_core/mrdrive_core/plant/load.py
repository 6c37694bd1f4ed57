"""Retarding torque of the working tool (the imitated coal pulverizer), eq. 12.

The paper's load (eq. 12) is proportional to the tool speed with a
superimposed step-wise fluctuation of speed-dependent amplitude,

    M_r = (M_n / Omega_n) * Omega_r * (1 + z * sgn(sin(k * theta_r))),

with negative values set to zero (the paper's text calls the fluctuation
ratio h and the frequency parameter z; in the formula they are z and k; the
paper uses 2 for both).  With z > 1 the clipping raises the mean of the
printed formula above (M_n/Omega_n) Omega_r: for z = 2 the levels are 3 and
0 times (M_n/Omega_n) Omega_r, the mean 1.5 times, and the drive could not
run at the paper's nominal point "M_n at 1680 rpm".  Two readings
(``reading``):

* ``"mean"`` (default): the shape of eq. 12 (clipped), scaled so that its
  mean over a revolution is the linear characteristic (M_n/Omega_n)
  Omega_r, i.e. M_n at Omega_n, the paper's nominal operating condition:
  M_r = (M_n/Omega_n) Omega_r max(0, 1 + z sgn(sin k theta_r)) / m(z), with
  m(z) = (max(0, 1 + z) + max(0, 1 - z))/2 (:func:`mean_factor`).  For z = 2
  the levels are 2 (M_n/Omega_n) Omega_r and 0: a step of twice the mean.
  For z <= 1 (no clipping) it is eq. 12 unchanged.
* ``"literal"``: eq. 12 as printed, clipped at 0 (mean m(z) (M_n/Omega_n)
  Omega_r, 1.5 for z = 2).

The argument for the default is in docs/motor.md ("Load").

Two alternatives for tests and experiments: a constant torque M_n and a
speed-proportional torque (M_n/Omega_n) Omega_r.

All three oppose forward rotation only: for Omega_r <= 0 the torque is 0.
(The paper only considers forward rotation; applied literally to backward
rotation eq. 12 would give a torque that *drives* the backward motion in its
(1 - z) phase.)  The "constant" brake is therefore a torque M_n for
Omega_r > 0 and 0 at or below standstill.

Units: torque N m, speed rad/s, angle rad.  ``retarding_torque`` is a numba
function (``retarding_torque_py`` its plain-Python reference) working on the
packed parameter array of :meth:`LoadParams.as_array`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from ..model.sections import LOAD

#: load types and their codes in the packed parameter array
LOAD_TYPES = LOAD.key("type").choices

#: readings of eq. 12's mean (see the module docstring)
READINGS = LOAD.key("reading").choices

#: indices into the packed parameter array
I_TYPE, I_MN, I_OMEGA_N, I_Z, I_K, I_SCALE, I_PHASE = 0, 1, 2, 3, 4, 5, 6
N_PARAMS = 7

#: the paper's nominal operating point: 21.5 N m at 1680 rpm
MN_DEFAULT = LOAD.default("Mn")
OMEGA_N_DEFAULT = LOAD.default("Omega_n")


@dataclass(frozen=True)
class LoadParams(LOAD.fields("LoadFields")):
    """Parameters of the retarding torque.

    The fields are the keys of a rig file's ``load:`` section, declared once
    (type, range, unit, default) in :data:`mrdrive_core.model.sections.LOAD`:

    type : "step" (eq. 12), "constant" (M_n) or "proportional"
        ((M_n/Omega_n) Omega_r).
    Mn : rated torque M_n [N m] (21.5; the rig's ``rated_torque_nm``).
    Omega_n : nominal angular velocity Omega_n [rad/s] (1680 rpm; the rig's
        ``rated_speed_rpm``).
    z : step fluctuation ratio of eq. 12 [-] (2: amplitude twice the mean).
    k : number of sin periods per tool revolution [-] (2: four steps per
        revolution).
    reading : "mean" (default: eq. 12's clipped shape scaled to the mean
        (M_n/Omega_n) Omega_r) or "literal" (eq. 12 as printed, clipped);
        only used by type "step".
    phase_rad : initial phase of the steps [rad]: sgn(sin(k theta_r +
        phase)) (0: the paper's eq. 12; another value is another start of
        the same tool, for tuning a controller on other runs).

    Raises ValueError naming a field out of its range.
    """

    def __post_init__(self):
        LOAD.check_object(self, "load parameter")

    @property
    def scale(self) -> float:
        """Factor on eq. 12's clipped shape: 1/m(z) for the "mean" reading,
        1 for "literal" [-]."""
        return 1.0 / mean_factor(self.z) if self.reading == "mean" else 1.0

    @classmethod
    def from_dict(cls, d: dict | None) -> "LoadParams":
        """Defaults overridden by a rig file's ``load:`` dict.

        Raises
        ------
        ValueError
            for a key that is not a field of LoadParams or a value out of
            its range (the key is named).
        """
        return LOAD.from_mapping(cls, d, "load")

    @classmethod
    def from_rig(cls, rig) -> "LoadParams":
        """The rig's load: its nameplate (Mn = ``rig.rated_torque_nm``,
        Omega_n = ``rig.rated_speed_rad_s``) and its ``load:`` section."""
        d = dict(getattr(rig, "load", None) or {})
        d["Mn"] = float(rig.rated_torque_nm)
        d["Omega_n"] = float(rig.rated_speed_rad_s)
        return cls.from_dict(d)

    def as_array(self) -> np.ndarray:
        """Pack as ``[type_code, Mn, Omega_n, z, k, scale, phase_rad]``
        (float64, shape (7,)); ``scale`` is :attr:`scale`."""
        return np.array([float(LOAD_TYPES.index(self.type)), self.Mn,
                         self.Omega_n, self.z, self.k, self.scale, self.phase_rad],
                        dtype=np.float64)


def retarding_torque_py(omega_r, theta_r, p_arr):
    """Retarding torque of the tool M_r [N m] (eq. 12 or an alternative).

    Parameters
    ----------
    omega_r : float
        Tool angular velocity Omega_r [rad/s] (mean over the tool element).
    theta_r : float
        Tool rotation angle theta_r [rad] (mean over the tool element).
    p_arr : (N_PARAMS,) ndarray
        :meth:`LoadParams.as_array`.

    Returns
    -------
    float
        M_r >= 0 [N m], opposing forward rotation (0 for omega_r <= 0).
    """
    code = int(p_arr[0])
    mn = p_arr[1]
    if omega_r <= 0.0:
        return 0.0
    if code == 1:  # constant
        return mn
    lin = mn / p_arr[2] * omega_r
    if code == 2:  # proportional
        return lin
    # eq. 12: (Mn/Omega_n) Omega_r (1 + z sgn(sin(k theta_r + phase))), clipped at 0,
    # times the reading's scale (1/m(z) for "mean", 1 for "literal")
    s = math.sin(p_arr[4] * theta_r + p_arr[6])
    sg = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
    m = lin * (1.0 + p_arr[3] * sg)
    return m * p_arr[5] if m > 0.0 else 0.0


#: numba-compiled :func:`retarding_torque_py` (same signature and result)
retarding_torque = numba.njit(cache=False)(retarding_torque_py)


def mean_factor(z: float) -> float:
    """m(z): mean of max(0, 1 + z sgn(sin(k theta))) over a revolution, z >= 0.

    sgn(sin(k theta)) is +1 and -1 on halves of the revolution (integer k),
    so the mean is (max(0, 1 + z) + max(0, 1 - z)) / 2: 1 for z <= 1 and
    (1 + z)/2 for z > 1 (1.5 for the paper's z = 2).  This is the mean of
    the "literal" reading over (M_n/Omega_n) Omega_r; the "mean" reading
    divides by it.
    """
    return 0.5 * (max(0.0, 1.0 + z) + max(0.0, 1.0 - z))


def mean_torque(params: LoadParams, omega_r) -> np.ndarray:
    """Mean retarding torque [N m] over a revolution at constant speed [rad/s].

    Vectorised over ``omega_r``; closed form (no sampling): for type "step"
    (M_n/Omega_n) Omega_r for the "mean" reading and m(z) (M_n/Omega_n)
    Omega_r for "literal" (:func:`mean_factor`), i.e. exactly M_n at Omega_n
    for the default.
    """
    w = np.maximum(np.asarray(omega_r, dtype=float), 0.0)
    if params.type == "constant":
        return np.where(w > 0, params.Mn, 0.0)
    lin = params.Mn / params.Omega_n * w
    if params.type == "proportional":
        return lin
    return lin * (mean_factor(params.z) * params.scale)
