"""The paper-like figures (PNG, matplotlib on the Agg backend).

Fig. 3 (eigenfunctions), Fig. 4 (driving and retarding torques), Figs. 5/9
(segment torques, uncontrolled vs controlled), Fig. 6 (k(t)), Figs. 7/8
(FRFs), the motor's start-up and torque-speed curve, the (k1, k2) sweep map
and the fatigue damage contributions.  Every function writes its PNG(s) and
returns the path(s); the data come from the library, never from here.

A function that writes one file takes its ``path``; one that writes several
takes the output folder ``out_dir`` (created if needed) and names the files
itself.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

def pyplot():
    """matplotlib.pyplot on the Agg backend."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _make_out_dir(out_dir) -> Path:
    """The output folder ``out_dir`` as a Path, created if needed."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return out_dir


def save(fig, path: Path) -> None:
    """Lay out, write a PNG (its folder created if needed), close the figure
    and say so on stderr."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    pyplot().close(fig)
    print(f"wrote {path}", file=sys.stderr)


def eigenfunctions(rig, path, n_modes: int = 3, n_elements: int = 74) -> Path:
    """Fig. 3-like figure: Theta_m(x) of the first modes (hybrid lines, FEM
    markers) with the element layout and the named segments below."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from ..model import fem, hybrid

    model = hybrid.build(rig)
    ms, wf, vf = fem.modes(rig, n_elements)
    x = np.linspace(0.0, rig.length_m, 1500)
    fig, axes = plt.subplots(n_modes + 1, 1, sharex=True, figsize=(9, 2.2 * n_modes + 2.4),
                             gridspec_kw={"height_ratios": [3] * n_modes + [2]})
    for k in range(1, n_modes + 1):
        ax = axes[k - 1]
        th = model.eigenfunction(k, x)
        f_h = model.omega(k) / (2 * math.pi)
        ax.plot(x, th, "k-", lw=1.6, label=f"hybrid  {f_h:.1f} Hz")
        v = vf[:, k]
        sign = np.sign(v @ model.eigenfunction(k, ms.x_m)) or 1.0
        ax.plot(ms.x_m, sign * v, "o", ms=3, mfc="none", color="tab:red",
                label=f"FEM({n_elements})  {wf[k] / (2 * math.pi):.1f} Hz")
        ax.axhline(0.0, color="0.6", lw=0.6)
        for seg in rig.segments:
            ax.axvline(seg.x_m, color="tab:blue", ls="--", lw=0.8)
        ax.set_ylabel(f"$\\Theta_{k}$ [-]")
        ax.set_ylim(-1.15, 1.15)
        ax.legend(loc="lower left", fontsize=8)
        ax.set_title(f"mode {k}: {f_h:.1f} Hz", fontsize=9, loc="right")
    ax = axes[-1]
    _draw_layout(ax, rig, Rectangle)
    ax.set_xlabel("x along the shaft [m]")
    fig.suptitle(f"Eigenfunctions of the drive system, rig '{rig.name}' "
                 f"(total inertia {rig.total_inertia_kgm2:.3f} kg m$^2$)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def _draw_layout(ax, rig, Rectangle) -> None:
    """Element layout: shafts (height = diameter, shaded = J_I layer), disks,
    couplings, motor/tool segments, dampers and the named segments."""
    dmax = max((2 * e.outer_radius_m for e in rig.shafts()), default=0.05)
    for e in rig.elements:
        if e.kind == "shaft":
            h = 2 * e.outer_radius_m / dmax * 0.35
            fc = "0.55" if e.inertia_layer_m4 > 0 else "0.8"
            ax.add_patch(Rectangle((e.x_start_m, -h / 2), e.length_m, h, fc=fc,
                                   ec="k", lw=0.6))
        elif e.kind == "disk":
            h = 0.5 + 0.4 * min(1.0, e.inertia_kgm2 / 0.08)
            ax.add_patch(Rectangle((e.x_m - 0.006, -h / 2), 0.012, h, fc="k"))
        else:
            w = max(e.length_m, 0.01)
            ax.add_patch(Rectangle((e.x_start_m, -0.25), w, 0.5, fc="none",
                                   ec="tab:green", hatch="////", lw=0.8))
    labels = ((rig.motor_segment, "motor", "tab:orange"),
              (rig.tool_segment, "tool", "tab:purple"))
    for (a, b), name, col in labels:
        ax.plot([a, b], [-0.62, -0.62], color=col, lw=4, solid_capstyle="butt")
        ax.text(0.5 * (a + b), -0.8, name, ha="center", va="top", fontsize=8, color=col)
    for d in rig.dampers:
        ax.plot([d.x_m], [0.62], "v", color="tab:red", ms=7)
        ax.text(d.x_m, 0.72, d.name, ha="center", va="bottom", fontsize=7, color="tab:red")
    for seg in rig.segments:
        ax.axvline(seg.x_m, color="tab:blue", ls="--", lw=0.8)
        ax.text(seg.x_m, -1.0, seg.name, rotation=0, ha="center", va="bottom",
                fontsize=7, color="tab:blue")
    ax.set_ylim(-1.05, 1.05)
    ax.set_yticks([])
    ax.set_xlim(-0.02 * rig.length_m, 1.02 * rig.length_m)
    ax.set_ylabel("layout")


def motor_startup(mp, lp, inertia: float, path, dt: float = 2e-5) -> Path:
    """Start-up torques/M_n and speed vs time; quasi-static T(n)/M_n."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plant import load, motor_runup, motor_steady

    run = motor_runup.simulate_rigid(mp, inertia, lp, t_end=1.2, dt=dt)
    mn = lp.Mn
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [2, 1]})
    ax.plot(run.t, run.T_e / mn, "k", lw=0.7, label="driving torque T_e / M_n")
    ax.plot(run.t, run.M_r / mn, color="0.6", lw=0.7, label="retarding torque M_r / M_n")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("torque / M_n [-]")
    ax.grid(True, alpha=0.3)
    axr = ax.twinx()
    axr.plot(run.t, run.omega * 30 / np.pi, "C0", lw=1.2, label="rotor speed n")
    axr.set_ylabel("speed n [rpm]", color="C0")
    lo, hi = ax.get_ylim()
    top = 1.05 * float(np.max(run.omega)) * 30 / np.pi
    axr.set_ylim(lo / hi * top, top)  # zero speed level with zero torque
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = axr.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="center right", fontsize=8)
    ax.set_title(f"direct-on-line start, rigid line {inertia:g} kg m^2, load '{lp.type}'")
    s = np.linspace(1.0, 1e-4, 800)
    n = (1 - s) * mp.omega_sync * 30 / np.pi
    ax2.plot(n, motor_steady.steady_state_torque(mp, s) / mn, "k", label="motor T(n) / M_n")
    ax2.plot(n, load.mean_torque(lp, n * np.pi / 30) / mn, "0.6", label="mean load / M_n")
    ax2.axhline(1.0, color="C1", ls="--", lw=0.8, label="M_n")
    ax2.set_xlabel("speed n [rpm]")
    ax2.set_ylabel("quasi-static torque / M_n [-]")
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def simulate_figures(res, mn: float, rig_name: str, model: str, out_dir,
                     damper_text: str = "dampers off") -> list[str]:
    """Fig. 4-like (drive torques) and Fig. 5-like (segment torques with their
    quasi-static part) of one simulated Trace; returns the two paths."""
    from ..analysis.measures import quasi_static

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = _make_out_dir(out_dir)
    files = []
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(res.t, res.motor_torque / mn, color="black", lw=0.8,
            label="electromagnetic (driving) torque T_e")
    ax.plot(res.t, res.retarding_torque / mn, color="0.6", lw=0.8,
            label="retarding torque M_r (eq. 12)")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("torque / Mn [-]")
    ax.set_title(f"Fig. 4-like: driving and retarding torques, {rig_name} rig, "
                 f"{model} model, {damper_text}")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right")
    fig.tight_layout()
    f = out_dir / "simulate_torques.png"
    fig.savefig(f, dpi=120)
    plt.close(fig)
    files.append(str(f))

    nseg = len(res.segment_names)
    fig, axes = plt.subplots(nseg, 1, figsize=(9, 2.6 * nseg), sharex=True, squeeze=False)
    qs = quasi_static(res, res.segment_torques)
    for i, name in enumerate(res.segment_names):
        ax = axes[i, 0]
        ax.plot(res.t, res.segment_torques[:, i] / mn, color="black", lw=0.7,
                label=f"elastic torque, {name}")
        ax.plot(res.t, qs[:, i] / mn, color="tab:orange", lw=1.2,
                label=f"quasi-static (low-pass {res.quasi_static_cutoff_hz:.1f} Hz)")
        ax.set_ylabel("torque / Mn [-]")
        ax.set_title(f"({chr(ord('a') + i)}) {name}", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time t [s]")
    fig.suptitle(f"Fig. 5-like: elastic torques of the named segments, {rig_name} rig, "
                 f"{model} model, {damper_text}")
    fig.tight_layout()
    f = out_dir / "simulate_segments.png"
    fig.savefig(f, dpi=120)
    plt.close(fig)
    files.append(str(f))
    return files


def compare_figures(out_dir, rig, results, ctrls) -> None:
    """Fig. 5/9-like torques (uncontrolled vs each controlled mode) and the
    Fig. 6-like k(t) of a ``compare`` run."""
    plt = pyplot()
    out_dir = _make_out_dir(out_dir)

    mn = float(rig.rated_torque_nm)
    fig_no = 9 if getattr(rig, "layout", "") == "reverse" else 5
    off = results["off"]
    for mode in ("semi-active", "passive"):
        if mode not in results:
            continue
        res = results[mode]
        n = len(res.segment_names)
        fig, axes = plt.subplots(n, 1, figsize=(9, 2.6 * n), sharex=True)
        for i, ax in enumerate(np.atleast_1d(axes)):
            ax.plot(off.t, off.segment_torques[:, i] / mn, color="black", lw=0.6,
                    label="uncontrolled (k = 0)")
            ax.plot(res.t, res.segment_torques[:, i] / mn, color="0.6", lw=0.6,
                    label=mode)
            ax.set_ylabel(f"T / Mn [-]\n{res.segment_names[i]}")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="upper right")
        np.atleast_1d(axes)[-1].set_xlabel("time t [s]")
        fig.suptitle(f"Fig. {fig_no}-like: elastic torques, {rig.name}, {mode}")
        save(fig, out_dir / f"torques_{rig.name}_{mode}.png")
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for mode, style in (("semi-active", "-"), ("passive", "--")):
        if mode not in results:
            continue
        res = results[mode]
        for j, name in enumerate(res.damper_names):
            ax.plot(res.t, res.k_effective[:, j], style,
                    color="black" if j == 0 else "0.55", lw=0.9,
                    label=f"{mode}: {name} (effective)")
    ctrl = ctrls.get("semi-active")
    if ctrl is not None and getattr(ctrl, "log", None):
        tt = np.array([r[0] for r in ctrl.log])
        kk = np.array([r[1] for r in ctrl.log])
        ax.plot(tt, kk[:, 0], ":", color="tab:blue", lw=0.7,
                label="semi-active: damper_1 command")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("damping coefficient k [N m s/rad]")
    ax.set_title(f"Fig. 6-like: control damping coefficients, {rig.name}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    save(fig, out_dir / f"k_{rig.name}.png")


def sweep_map(out_dir, rig, res) -> None:
    """RMS maps over the (k1, k2) grid of a ``sweep.SweepResult``."""
    plt = pyplot()
    out_dir = _make_out_dir(out_dir)

    maps = [(n, res.rms_over_mn[:, :, i]) for i, n in enumerate(res.segment_names)]
    maps.append(("all segments", res.rms_all_over_mn))
    ncol = 2
    nrow = (len(maps) + 1) // 2
    fig, axes = plt.subplots(nrow, ncol, figsize=(10, 4.0 * nrow), squeeze=False)
    x, y = np.log10(res.k2), np.log10(res.k1)
    for ax, (name, z) in zip(axes.ravel(), maps):
        pc = ax.pcolormesh(x, y, z, shading="nearest", cmap="viridis")
        i, j = np.unravel_index(int(np.argmin(z)), z.shape)
        ax.plot(x[j], y[i], "w*", ms=12, label="minimum")
        ax.set_xlabel("log10 k2  (k2 in N m s/rad)")
        ax.set_ylabel("log10 k1  (k1 in N m s/rad)")
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=7, loc="lower left")
        fig.colorbar(pc, ax=ax, label="RMS(T) / Mn [-]")
    for ax in axes.ravel()[len(maps):]:
        ax.set_visible(False)
    fig.suptitle(f"RMS elastic torque over the damper coefficients, {rig.name}, "
                 f"{res.duration_s:g} s start-up")
    save(fig, out_dir / f"sweep_{rig.name}.png")


def fatigue_damage(rig_name, damage, sn, out_dir) -> Path:
    """Damage contributions per equivalent amplitude bin, per segment:
    top row per start-up, bottom row per hour of steady operation."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from ..analysis import fatigue as fa

    segs = list(damage)
    amps = [a for modes in damage.values() for sd in modes.values()
            for a in np.concatenate([sd.startup.amplitudes_eq,
                                     sd.steady.amplitudes_eq])
            if np.isfinite(a) and a > 0]
    hi = max(amps) if amps else 1e6
    edges = np.geomspace(max(hi * 1e-4, 1e3), hi * 1.0001, 41)
    fig, axes = plt.subplots(2, len(segs), figsize=(4.2 * len(segs), 6.5),
                             squeeze=False, sharex="col")
    centers = np.sqrt(edges[1:] * edges[:-1]) / 1e6

    def nz(y):
        y = np.asarray(y, dtype=float)
        return np.where(y > 0, y, np.nan)

    for j, seg in enumerate(segs):
        drawn = [False, False]
        for mode, sd in damage[seg].items():
            top = fa.damage_by_amplitude(sd.startup, edges)
            if np.any(top > 0):
                axes[0, j].step(centers, nz(top), where="mid", label=mode)
                drawn[0] = True
            dur = sd.steady.duration_s
            if dur > 0:
                bot = fa.damage_by_amplitude(sd.steady, edges) * 3600.0 / dur
                if np.any(bot > 0):
                    axes[1, j].step(centers, nz(bot), where="mid", label=mode)
                    drawn[1] = True
        axes[0, j].set_title(seg)
        for i, what in enumerate(("damage per start-up [-]",
                                  "damage per hour [1/h]")):
            ax = axes[i, j]
            ax.set_xscale("log")
            ax.set_ylabel(what)
            ax.grid(True, which="both", alpha=0.3)
            ax.axvline(sn.endurance_amplitude_pa / 1e6, color="k", ls=":",
                       lw=0.8, label="Basquin amplitude at N_e")
            if drawn[i]:
                ax.set_yscale("log")
                top_y = ax.get_ylim()[1]
                ax.set_ylim(top_y * 1e-10, top_y)    # the decades that matter
            else:
                ax.text(0.5, 0.5, "no damage", transform=ax.transAxes,
                        ha="center")
            ax.legend(fontsize=7)
        axes[1, j].set_xlabel("Goodman-equivalent shear amplitude [MPa]")
    fig.suptitle(f"Fatigue damage contributions, rig {rig_name}")
    fig.tight_layout()
    path = _make_out_dir(out_dir) / f"fatigue_{rig_name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def report_torques(out_dir, rig_name, mn, sims, fig_no):
    """Fig. 5/9-like torques of the report: uncontrolled and semi-active
    recordings of one rig."""
    plt = pyplot()
    off, ctl = sims.get("off"), sims.get("semi-active")
    ref = off or ctl
    n = len(ref.segment_names)
    fig, axes = plt.subplots(n, 1, figsize=(9, 2.5 * n), sharex=True)
    for i, ax in enumerate(np.atleast_1d(axes)):
        if off is not None:
            ax.plot(off.t, off.segment_torques[:, i] / mn, color="black", lw=0.6,
                    label="uncontrolled (k = 0)")
        if ctl is not None:
            ax.plot(ctl.t, ctl.segment_torques[:, i] / mn, color="0.6", lw=0.6,
                    label="semi-active (eq. 9)")
        ax.set_ylabel(f"T / Mn [-]\n{ref.segment_names[i]}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("time t [s]")
    fig.suptitle(f"Fig. {fig_no}-like: elastic torques of the named segments, rig {rig_name}")
    path = _make_out_dir(out_dir) / f"fig{fig_no}_torques_{rig_name}.png"
    save(fig, path)
    return path


def report_drive_torques(out_dir, sims_by_rig, mn):
    """Fig. 4-like driving and retarding torques of the report, one panel per rig."""
    plt = pyplot()
    fig, axes = plt.subplots(len(sims_by_rig), 1, figsize=(9, 3 * len(sims_by_rig)),
                             squeeze=False)
    for ax, (rig_name, sims) in zip(axes[:, 0], sims_by_rig.items()):
        r = sims.get("off") or next(iter(sims.values()))
        ax.plot(r.t, r.motor_torque / mn, color="black", lw=0.6, label="motor torque T_e")
        ax.plot(r.t, r.retarding_torque / mn, color="0.6", lw=0.6, label="retarding torque M_r")
        ax.set_ylabel("torque / Mn [-]")
        ax.set_title(f"rig {rig_name} (uncontrolled run)", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time t [s]")
    fig.suptitle("Fig. 4-like: driving and retarding torques during the start-up")
    path = _make_out_dir(out_dir) / "fig4_drive_torques.png"
    save(fig, path)
    return path


def report_k(out_dir, sims_by_rig):
    """Fig. 6-like semi-active k_j(t) of the report, both rigs."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for (rig_name, sims), color in zip(sims_by_rig.items(), ("black", "0.6")):
        r = sims.get("semi-active")
        if r is None:
            continue
        for j, name in enumerate(r.damper_names):
            ax.plot(r.t, r.k_effective[:, j], color=color, lw=0.9,
                    ls="-" if j == 0 else "--", label=f"{rig_name}: {name}")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("damping coefficient k [N m s/rad]")
    ax.set_title("Fig. 6-like: semi-active damping coefficients k_j(t) in effect "
                 "(nominal black, reverse grey)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    path = _make_out_dir(out_dir) / "fig6_k.png"
    save(fig, path)
    return path


def report_frfs(out_dir, rig, setup):
    """Fig. 7/8-like FRFs of the report at a few constant k and the eq. 10 k0."""
    from ..control import frf

    plt = pyplot()
    out_dir = _make_out_dir(out_dir)
    m = setup.model
    band = m.freq_hz <= 300.0
    f = m.freq_hz[band]
    ks = [0.0, float(setup.k_min.min()), 0.3, 1.0, float(setup.k_max.max())]
    paths = []
    for s, title, fig_no in (("e", "excited by the electric motor", 7),
                             ("r", "excited by the power receiver", 8)):
        fig, ax = plt.subplots(figsize=(8, 4))
        for k in ks:
            ax.semilogy(f, frf.frf(m, np.full(m.n_dampers, k), s)[band], lw=1.0,
                        label=f"k = {k:g} N m s/rad")
        ax.semilogy(f, frf.frf(m, setup.passive.k, s)[band], lw=2.0, color="black",
                    label=f"k0 (eq. 10) = {np.round(setup.passive.k, 3).tolist()}")
        ax.set_xlabel("frequency f [Hz]")
        ax.set_ylabel(f"FRF_{s}(f, k) [N m / N m]")
        ax.set_title(f"Fig. {fig_no}-like: FRF {title}, rig {rig.name}", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        path = out_dir / f"fig{fig_no}_frf_{s}_{rig.name}.png"
        save(fig, path)
        paths.append(path)
    return paths


def frf_figures(out_dir, rig, curves: dict, f: np.ndarray, setup) -> None:
    """Fig. 7/8-like FRF curves (``frfs.frf_curves``) and the (f, k) maps
    for k1 = k2 = k over the device range."""
    from ..control import frf

    plt = pyplot()
    out_dir = _make_out_dir(out_dir)
    m = setup.model
    band = m.freq_hz <= f[-1] + 1e-9
    kmin, kmax = float(setup.k_min.min()), float(setup.k_max.max())
    k0 = setup.passive.k
    for s, title, fig_no in (("e", "excited by the electric motor", 7),
                             ("r", "excited by the power receiver", 8)):
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for name, c in curves.items():
            ax.semilogy(f, c[s], label=f"k = {name} N m s/rad",
                        lw=2.0 if name.startswith("k0") else 1.0)
        ax.set_xlabel("frequency f [Hz]")
        ax.set_ylabel(f"FRF_{s}(f, k) [N m / N m]")
        ax.set_title(f"Fig. {fig_no}-like: FRF of the damped drive line "
                     f"{title} ({rig.name})")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        save(fig, out_dir / f"frf_{rig.name}_{s}.png")
        # the (f, k) surface as a map, k1 = k2 = k over the device range
        kk = np.geomspace(max(kmin, 1e-3 * kmax), kmax, 60)
        z = frf.frf(m, np.repeat(kk[:, None], m.n_dampers, axis=1), s)[:, band]
        fig, ax = plt.subplots(figsize=(8, 4.5))
        pc = ax.pcolormesh(f, kk, np.log10(z), shading="nearest", cmap="viridis")
        ax.set_yscale("log")
        ax.set_xlabel("frequency f [Hz]")
        ax.set_ylabel("k1 = k2 = k [N m s/rad]")
        ax.axhline(float(np.exp(np.mean(np.log(k0)))), color="w", ls="--", lw=1,
                   label="eq. 10 optimum (geometric mean of k0)")
        ax.legend(fontsize=7, loc="upper left")
        fig.colorbar(pc, ax=ax, label=f"log10 FRF_{s} [-]")
        ax.set_title(f"Fig. {fig_no}-like map: FRF_{s}(f, k), {rig.name}")
        save(fig, out_dir / f"frf_{rig.name}_{s}_map.png")


# ---------------------------------------------------------------------------
# identification and prediction (docs/identification.md)
# ---------------------------------------------------------------------------
def identification_f2(f2_result: dict, peak_segments, peak_range, share_min, path) -> Path:
    """The f2 scan of ``identification.unknowns.identify_f2``: the uncontrolled
    dynamic peaks of the most affected segments against the paper's range
    (top) and the mode-2 share of the start-up torque between the dampers
    against the FFT remark's threshold (bottom); the identified (FFT-bound)
    and the peaks-only f2 marked."""
    plt = pyplot()
    pts = sorted(f2_result["scan"] + f2_result["fine"], key=lambda s: s["f2_hz"])
    f = np.array([s["f2_hz"] for s in pts])
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(9, 6.5))
    for seg, st in zip(peak_segments, ("k-", "k--")):
        a1.plot(f, [s["peaks_dynamic"][seg] for s in pts], st, lw=1.3,
                label=f"{seg} (dynamic peak)")
    a1.axhspan(*peak_range, color="tab:green", alpha=0.15,
               label=f"paper: 'almost {peak_range[0]:g}-{peak_range[1]:g}' Mn")
    a2.plot(f, [s["mode2_share"] for s in pts], "k.-", lw=1)
    a2.axhline(share_min, color="tab:red", ls="--", lw=1, label=f"FFT remark: >= {share_min:g}")
    for a in (a1, a2):
        a.axvline(f2_result["f2_hz"], color="tab:blue", lw=1.5,
                  label=f"identified {f2_result['f2_hz']:.1f} Hz")
        a.axvline(f2_result["peaks_only"]["f2_hz"], color="tab:orange", lw=1.2, ls=":",
                  label=f"peaks only {f2_result['peaks_only']['f2_hz']:.1f} Hz")
        a.grid(alpha=0.3)
        a.set_xscale("log")
        a.legend(fontsize=8)
    a1.set_ylabel("uncontrolled peak / Mn")
    a2.set_ylabel("mode-2 share, start-up,\nbetween the dampers")
    a2.set_xlabel("f2 [Hz] (f1, f3, J held)")
    a1.set_title("Identification of f2 (nominal rig, uncontrolled start-ups, window 0-1 s)")
    save(fig, Path(path))
    return Path(path)


_PANELS = (("nominal", "passive"), ("nominal", "semi-active"),
           ("reverse", "passive"), ("reverse", "semi-active"))


def reduction_chart(data: dict, path, identified=None) -> Path:
    """The four dynamic reductions over (ring inertia, mode-1 damping)
    (``prediction.chart``): filled contours, the paper's value (red) and
    +-5 points (white dashed), the +20 % run-up contour (orange), the ring
    cap and the zeta1 bound (black), the identified point (star)."""
    plt = pyplot()
    rows, Js, Zs = data["rows"], list(data["rings"]), list(data["zeta1"])
    cap, (zlo, zhi) = data["ring_cap_kgm2"], data["zeta_bounds"]
    fig, axes = plt.subplots(2, 2, figsize=(12.5, 9.5), sharex=True, sharey=True)
    for ax, (rig, mode) in zip(axes.ravel(), _PANELS):
        V = np.full((len(Zs), len(Js)), np.nan)
        R = np.full_like(V, np.nan)
        Y = np.full_like(V, np.nan)
        for r in rows:
            if r["rig"] != rig:
                continue
            i, j = Zs.index(r["zeta1_target"]), Js.index(r["ring_kgm2"])
            V[i, j] = r["reduction"][mode]
            R[i, j] = 100 * r["retardation"]
            Y[i, j] = 100 * r["zeta"][0]
        y = np.nanmean(Y, axis=1)
        X, YY = np.meshgrid(Js, y)
        paper = data["paper"][rig][mode]
        cs = ax.contourf(X, YY, V, levels=np.arange(20, 101, 5), cmap="viridis")
        c = ax.contour(X, YY, V, levels=[paper - 5, paper, paper + 5], colors=["w", "r", "w"],
                       linestyles=["--", "-", "--"], linewidths=[1, 2, 1])
        ax.clabel(c, fmt="%.1f %%", fontsize=8)
        if np.nanmax(R) > 100 * data["retardation_max"]:
            cr = ax.contour(X, YY, R, levels=[100 * data["retardation_max"]],
                            colors="orange", linewidths=2)
            ax.clabel(cr, fmt="run-up +%.0f %%", fontsize=8)
        ax.axvline(cap, color="k", lw=1.5, ls="-.")
        ax.axhline(100 * zlo, color="k", lw=0.9, ls=":")
        ax.axhline(100 * zhi, color="k", lw=0.9, ls=":")
        ax.axvspan(cap, max(Js), color="k", alpha=0.12)
        if identified is not None:
            ax.plot([identified[0]], [100 * identified[1]], "r*", ms=15, mec="k")
        for i in range(len(Zs)):
            for j in range(len(Js)):
                if np.isfinite(V[i, j]):
                    ax.text(Js[j], y[i], f"{V[i, j]:.0f}", fontsize=7, ha="center",
                            va="center", color="k" if V[i, j] > 72 else "w")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(min(Js) / 1.2, max(Js) * 1.2)
        ax.set_ylim(np.nanmin(y) / 1.3, np.nanmax(y) * 1.3)
        ax.set_xticks(Js)
        ax.set_xticklabels([f"{v:g}" for v in Js], rotation=45, fontsize=8)
        ax.set_yticks(y)
        ax.set_yticklabels([f"{v:.2g}" for v in y], fontsize=8)
        ax.minorticks_off()
        ax.set_title(f"{rig} {mode}: dynamic RMS % of off (paper {paper} %, red)", fontsize=10)
        fig.colorbar(cs, ax=ax)
    for ax in axes[1]:
        ax.set_xlabel("ring inertia per damper [kg m²] (dash-dot: cap 0.02; grey: beyond)")
    for ax in axes[:, 0]:
        ax.set_ylabel("mode-1 damping ratio ζ1 [%] (dotted: bound 0.05-1 %)")
    fig.suptitle("Dynamic reduction (paper's measure, window 0-1 s) over ring inertia and "
                 "mode-1 damping; other unknowns identified; orange: passive run-up +20 %; "
                 "star: identified", fontsize=10)
    save(fig, Path(path))
    return Path(path)


def tornado_chart(data: dict, path) -> Path:
    """Tornado of ``prediction.tornado``: per reduction, the change when each
    unknown is moved to the low (blue) and high (red) end of its bound."""
    plt = pyplot()
    cases = data["cases"]
    fig, axes = plt.subplots(1, 4, figsize=(19, 0.55 * len(cases) + 2.2), sharey=True)
    for ax, (rig, mode) in zip(axes, _PANELS):
        b = data["base"][rig][mode]
        for i, c in enumerate(cases):
            lo, hi = c["low"][rig][mode], c["high"][rig][mode]
            ax.barh(i, lo, left=b, color="tab:blue", alpha=0.85)
            ax.barh(i, hi, left=b, color="tab:red", alpha=0.85)
            ax.text(b + min(lo, hi, 0) - 0.5, i, f"{lo:+.1f} / {hi:+.1f}", ha="right",
                    va="center", fontsize=7)
        paper = data["paper"][rig][mode]
        ax.axvline(b, color="k", lw=1)
        ax.axvline(paper, color="tab:green", ls="--", lw=1.5)
        ax.set_title(f"{rig} {mode}: {b:.1f} % (paper {paper} %, green)", fontsize=10)
        ax.set_xlabel("dynamic RMS, % of uncontrolled")
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(range(len(cases)))
    axes[0].set_yticklabels([c["label"] for c in cases], fontsize=8)
    axes[0].invert_yaxis()
    fig.suptitle("Tornado: each unknown at the low (blue) / high (red) end of its bound, the "
                 "others identified (change in points)", fontsize=10)
    save(fig, Path(path))
    return Path(path)
