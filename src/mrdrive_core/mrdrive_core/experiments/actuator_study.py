"""The laws with the current-driven MR actuator (issue 21, docs/actuator.md).

``measure`` runs passive (eq. 10), semi-active (eq. 9) and feedback on a rig
with three actuators: the paper's viscous damper (the viscous rig file), the
Bingham drum through the inverse model and through the naive constant current
map (the ``<rig>_bingham`` file; ``closed_loop.compare`` runs both), and
reports the paper's measure (dynamic RMS % of off) with the largest damper
torque and the share of the start-up in which the drum could not deliver
the commanded torque.  ``omega_sweep`` repeats the Bingham runs over the
smoothing speed of the sign.  ``torque_chart`` draws the commanded
(-k_cmd slip) against the achieved damper torque over the start-up.

Every function takes rigs by name or as loaded Rigs; SI units.
"""
from __future__ import annotations

import numpy as np

from ..control import registry
from ..model.rig import load_rig, with_parameters
from . import closed_loop

#: the laws measured: every built-in law but "off" (passive, semi-active, feedback)
LAWS = tuple(m for m in registry.DEFAULT_LAWS if m != "off")
#: the end of the start-up the chart shows [s]
CHART_T_END = 0.6


def _rig(r):
    return load_rig(r) if isinstance(r, str) else r


def damper_series(trace, d: int):
    """(t, commanded, achieved) of damper d in a Trace: commanded = -k_cmd
    slip (the viscous torque the law asks at the slip), achieved = M_D [N m]."""
    names = list(trace.sensor_names)
    name = trace.schema.damper_names[d]
    slip = (np.asarray(trace.sensor_speeds)[:, names.index(name)]
            - np.asarray(trace.ring_speeds)[:, d])
    kc = np.asarray(trace.k_command)[:, d]
    return np.asarray(trace.t), -kc * slip, np.asarray(trace.damper_torques)[:, d]


def shortfall(trace, t_end: float = 1.0) -> dict:
    """Over t <= t_end: RMS of (achieved - commanded) damper torque as % of
    the commanded RMS, and the largest |achieved| [N m], both dampers pooled."""
    err, ref, peak = 0.0, 0.0, 0.0
    for d in range(len(trace.schema.damper_names)):
        t, c, a = damper_series(trace, d)
        m = t <= t_end + 1e-12
        err += float(np.sum((a[m] - c[m]) ** 2))
        ref += float(np.sum(c[m] ** 2))
        peak = max(peak, float(np.max(np.abs(a[m]))))
    return {"torque_error_percent": 100.0 * np.sqrt(err / ref) if ref > 0 else None,
            "max_damper_torque_nm": peak}


def measure(rig: str = "nominal", laws=LAWS, bingham_rig: str | None = None) -> dict:
    """{"rig", "laws": {law: {"viscous", "inverse", "naive": {dynamic_percent_of_off,
    torque_error_percent, max_damper_torque_nm}}}, "actuator"} and the two
    Comparisons under "comparisons" (not JSON)."""
    rv = _rig(rig)
    rb = _rig(bingham_rig or f"{rv.name}_bingham")
    modes = ("off",) + tuple(laws)
    cv = closed_loop.compare(rv, modes=modes)
    cb = closed_loop.compare(rb, modes=modes)
    out = {}
    for law in laws:
        row = {}
        for kind, summ, tr in (("viscous", cv.modes[law], cv.traces[law]),
                               ("inverse", cb.modes[law], cb.traces[law]),
                               ("naive", cb.naive_modes[law], cb.traces[f"{law}@naive"])):
            row[kind] = {"dynamic_percent_of_off": summ.dynamic_percent_of_off,
                         **shortfall(tr)}
        out[law] = row
    return {"rig": rv.name, "bingham_rig": rb.name, "laws": out,
            "actuator": cb.actuator, "comparisons": {"viscous": cv, "bingham": cb}}


def omega_sweep(rig: str = "nominal_bingham", values=(0.25, 0.5, 1.0, 2.0),
                laws=LAWS) -> dict:
    """{omega_s: {law: dynamic % of off}} of the Bingham rig through the
    inverse model, the smoothing speed of tanh(slip / omega_s) varied."""
    base = _rig(rig)
    setup = closed_loop.control_setup(base)
    out = {}
    for w in values:
        r = with_parameters(base, {"mr_actuator.omega_s_rad_s": float(w)})
        c = closed_loop.compare(r, modes=("off",) + tuple(laws), setup=setup,
                                naive_map=False)
        out[float(w)] = {law: c.modes[law].dynamic_percent_of_off for law in laws}
    return out


#: the assumed drum parameters and their bounds (nominal_bingham.yaml)
BOUNDS = {"mr_actuator.wall_saturation_t": (1.4, 1.8),
          "mr_actuator.amplifier_voltage_v": (24.0, 96.0),
          "mr_actuator.coil_turns": (60.0, 300.0)}


def bounds_sweep(rig: str = "nominal_bingham", bounds=None, laws=LAWS) -> dict:
    """{path: {value: {law: dynamic % of off}}} of the Bingham rig through the
    inverse model with one assumed parameter at each end of its bound."""
    base = _rig(rig)
    setup = closed_loop.control_setup(base)
    out = {}
    for path, ends in (bounds or BOUNDS).items():
        out[path] = {}
        for v in ends:
            r = with_parameters(base, {path: float(v)})
            c = closed_loop.compare(r, modes=("off",) + tuple(laws), setup=setup,
                                    naive_map=False)
            out[path][float(v)] = {law: c.modes[law].dynamic_percent_of_off for law in laws}
    return out


def torque_chart(path, result: dict, damper: int = 0, t_end: float = CHART_T_END) -> None:
    """PNG: per law, the commanded (-k_cmd slip) and the achieved torque of
    ``damper`` over the start-up, viscous / inverse / naive (matplotlib Agg)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cv = result["comparisons"]["viscous"]
    cb = result["comparisons"]["bingham"]
    laws = list(result["laws"])
    fig, axes = plt.subplots(len(laws), 3, figsize=(13, 3.0 * len(laws)), sharex=True,
                             squeeze=False)
    ty = result["actuator"]["yield_torque_max_nm"]
    for i, law in enumerate(laws):
        for j, (title, tr) in enumerate((("viscous (eq. 6)", cv.traces[law]),
                                         ("Bingham, inverse model", cb.traces[law]),
                                         ("Bingham, naive map", cb.traces[f"{law}@naive"]))):
            ax = axes[i, j]
            t, c, a = damper_series(tr, damper)
            m = t <= t_end
            ax.plot(t[m], c[m], color="0.6", lw=1.0, label="commanded -k_cmd slip")
            ax.plot(t[m], a[m], color="C3" if j else "C0", lw=0.8, label="achieved M_D")
            if j:
                ax.axhline(ty, color="k", ls=":", lw=0.7)
                ax.axhline(-ty, color="k", ls=":", lw=0.7)
            summ = (cv.modes[law] if j == 0 else cb.modes[law] if j == 1
                    else cb.naive_modes[law])
            ax.set_title(f"{law}: {title} ({summ.dynamic_percent_of_off:.1f} % of off)",
                         fontsize=9)
            if j == 0:
                ax.set_ylabel("damper torque [N m]")
            if i == len(laws) - 1:
                ax.set_xlabel("t [s]")
            if i == 0 and j == 0:
                ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{result['rig']}: damper {damper + 1}, commanded vs achieved torque over the "
                 f"start-up (dotted: the drum's T_y,max = {ty:.0f} N m)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
