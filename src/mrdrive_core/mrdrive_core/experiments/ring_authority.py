"""The authority of the ring dampers: the measurements behind
docs/control.md §7 (why our reduction differs from the paper's); no ROS.

* ``ring_authority``: per mode, the modal mass ratio mu of the ring
  dampers and Den Hartog's bound on the damping an untuned viscous ring
  damper can add;
* ``with_dampers``: a rig copy with other ring inertia / k range (the line,
  hence the calibration, is untouched);
* ``constant_k_sweep``: constant-k start-ups against the uncontrolled run;
* ``band_shares``: spectral shares of each segment's dynamic torque.

Units: J in kg m^2, k in N m s/rad, frequencies in Hz, torques in N m.

Example (the §7.3 sweep, about 10 s per rig)::

    from mrdrive_core.experiments import ring_authority
    rig = ring_authority.with_dampers(reverse, k_max=1e4)   # reverse: the loaded Rig
    ring_authority.constant_k_sweep(rig, [2.0, 2.83, 4.0, 5.66])
"""
from __future__ import annotations


import numpy as np

from ..analysis.measures import STARTUP_S, quasi_static, rms, static_response
from ..model.lines import build_line
from ..model.rig import with_parameters
from ..plant import plant


def with_dampers(rig, **fields):
    """Copy of ``rig`` with every damper's ``fields`` replaced (e.g.
    ``ring_inertia_kgm2=0.02, k_max=1e4``), validated like a rig file.

    The change goes through ``rig.with_parameters``, so it is in the copy's
    data too and survives a later ``with_parameters``."""
    return with_parameters(rig, {f"dampers[{i}].{key}": value
                                 for i in range(len(rig.dampers))
                                 for key, value in fields.items()})


def ring_authority(line, ring_inertia_kgm2) -> list[dict]:
    """Damping authority of the ring dampers for every elastic mode.

    mu_m = sum_j J_j Theta_m(x_j)^2 with M-normalised modes (Theta^T M
    Theta = 1), so mu_m is the ring inertia over the modal inertia at the
    damper positions.  An untuned viscous (Lanchester) damper keeps the
    resonance amplification at least 1 + 2/mu (Den Hartog), i.e. adds at
    most zeta = mu / (2 (2 + mu)); its optimal coefficient is
    k_opt,j = J_j omega sqrt(2 / ((1 + mu)(2 + mu))) per damper (rings at
    similar modal amplitudes act as one ring of sum J_j with sum k_j).

    Parameters
    ----------
    line : LinearLine (modal or FEM).
    ring_inertia_kgm2 : (n_d,) ring inertias J_j [kg m^2].

    Returns
    -------
    list of dicts per elastic mode: f_hz, zeta (inherent, from the line's
    C), mu, zeta_added_max, k_opt (n_d,) [N m s/rad].
    """
    from scipy.linalg import eigh
    J = np.asarray(ring_inertia_kgm2, dtype=float)
    w2, phi = eigh(line.K, line.M)
    cm = phi.T @ line.C @ phi
    out = []
    for m in np.flatnonzero(w2 > 1e-9 * float(np.max(w2))):
        w = float(np.sqrt(w2[m]))
        th = line.B_damper.T @ phi[:, m]
        mu = float(np.sum(J * th ** 2))
        out.append({"f_hz": w / (2 * np.pi), "zeta": float(cm[m, m]) / (2 * w),
                    "mu": mu, "zeta_added_max": mu / (2 * (2 + mu)),
                    "k_opt": J * w * np.sqrt(2 / ((1 + mu) * (2 + mu)))})
    return out


def percent_measures(res, ref, line) -> dict:
    """RMS of ``res`` as % of ``ref`` (two Traces of one rig): total,
    dynamic (f1/4 low-pass removed), resonant (static response removed),
    start-up (t < STARTUP_S) and steady; all three segments together."""
    T, T0 = res.segment_torques, ref.segment_torques
    early = ref.t < STARTUP_S
    D, D0 = T - quasi_static(res, T), T0 - quasi_static(ref, T0)
    R, R0 = T - static_response(line, res), T0 - static_response(line, ref)
    return {"all": 100 * rms(T) / rms(T0), "dynamic": 100 * rms(D) / rms(D0),
            "resonant": 100 * rms(R) / rms(R0),
            "startup": 100 * rms(T[early]) / rms(T0[early]),
            "steady": 100 * rms(T[~early]) / rms(T0[~early])}


def constant_k_sweep(rig, k_values, duration_s: float = 1.5, model: str = "hybrid"):
    """Constant equal k on every damper, one start-up per value.

    Returns a list of dicts {k, all, dynamic, resonant, startup, steady}
    (% of the uncontrolled k = 0 run, see ``percent_measures``).
    """
    line = build_line(rig, model)
    ref = plant.simulate(rig, duration_s=duration_s, model=model)
    nd = len(rig.dampers)
    rows = []
    for k in k_values:
        kk = np.full(nd, float(k))
        res = plant.simulate(rig, duration_s=duration_s, model=model,
                             controller=lambda s, kk=kk: kk.copy())
        rows.append({"k": float(k), **percent_measures(res, ref, line)})
    return rows


def band_shares(res, bands_hz, t_from: float = 0.0, t_to: float = np.inf) -> dict:
    """Share of the spectral energy (Hann window) of each segment's dynamic
    torque T - T_qs in frequency bands, over t_from <= t < t_to [s].

    bands_hz : sequence of (lo, hi) [Hz]. Returns {segment: [share...]}
    (fractions of the total energy of that window).
    """
    T = res.segment_torques
    D = T - quasi_static(res, T)
    sel = (res.t >= t_from) & (res.t < t_to)
    fs = 1.0 / (res.t[1] - res.t[0])
    x = D[sel]
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x))[:, None], axis=0)) ** 2
    f = np.fft.rfftfreq(len(x), 1 / fs)
    tot = spec.sum(axis=0)
    return {name: [float(spec[(f >= lo) & (f < hi), i].sum() / tot[i])
                   for lo, hi in bands_hz]
            for i, name in enumerate(res.segment_names)}
