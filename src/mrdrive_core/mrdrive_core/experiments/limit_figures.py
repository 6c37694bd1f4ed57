"""Figures of the limit: the gradient check (adjoint vs central differences),
the convergence of the starts and the optimal schedule k(t) (PNG, Agg).

Units: k in N m s/rad, times in s (ms on the axes), measures in %.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..optimal.limit import LimitProblem, LimitSettings


def gradient_check(rig, duration_s: float = 0.4, interval_s: float = 0.005,
                   seed: int = 0, rel_step: float = 1e-4) -> dict:
    """dJ/dK of the paper's measure on a short run (window = the run) by the
    adjoint and by central differences, for every interval of both dampers,
    at a random schedule in the device range.  Returns {"times", "adjoint",
    "finite_difference" (n_int, nd), "max_rel_error" (over components larger
    than 1e-3 of the largest)}."""
    prob = LimitProblem(rig, LimitSettings(duration_s=duration_s, window_s=duration_s,
                                           interval_s=interval_s))
    rng = np.random.default_rng(seed)
    lo, hi = np.log(prob.k_min), np.log(prob.k_max)
    K = np.exp(rng.uniform(lo, hi, (prob.n_int, prob.nd)))
    u = prob.to_u(K)
    _, g = prob.value_grad(u)
    G = g.reshape(prob.n_int, prob.nd) / K             # dJ/dK
    F = np.zeros_like(G)
    for i in range(prob.n_int):
        for d in range(prob.nd):
            h = rel_step * K[i, d]
            up, um = K.copy(), K.copy()
            up[i, d] += h
            um[i, d] -= h
            F[i, d] = (prob.value(prob.to_u(up)) - prob.value(prob.to_u(um))) / (2 * h)
    big = np.abs(F) > 1e-3 * np.abs(F).max()
    err = float(np.max(np.abs(G[big] - F[big]) / np.abs(F[big])))
    return {"times": prob.times.tolist(), "adjoint": G.tolist(),
            "finite_difference": F.tolist(), "max_rel_error": err}


def gradient_check_png(check: dict, path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(check["times"]) * 1e3
    G, F = np.asarray(check["adjoint"]), np.asarray(check["finite_difference"])
    fig, axes = plt.subplots(G.shape[1], 1, figsize=(7, 2.4 * G.shape[1]), sharex=True)
    for d, ax in enumerate(np.atleast_1d(axes)):
        ax.plot(t, F[:, d], "o", ms=5, mfc="none", label="central differences")
        ax.plot(t, G[:, d], ".-", lw=0.8, label="adjoint")
        ax.set_ylabel(f"dJ/dk{d + 1} [%/(N m s/rad)]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    ax.set_xlabel("interval start [ms]")
    fig.suptitle(f"gradient check: max relative error {check['max_rel_error']:.1e}",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def convergence_png(results: dict, path) -> None:
    """Objective per L-BFGS-B iteration of every start; ``results`` {rig:
    LimitResult as a dict}."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(5 * len(results), 3.4), squeeze=False)
    for ax, (name, lim) in zip(axes[0], results.items()):
        for start, s in lim["starts"].items():
            ax.plot(s["history"], label=f"from {start}")
        ax.set_xlabel("L-BFGS-B iteration")
        ax.set_ylabel("dynamic RMS, % of off")
        ax.set_title(f"{name}: limit {lim['dynamic_percent_of_off']:.2f} %")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def schedule_png(results: dict, path) -> None:
    """The optimal k(t) of each rig (step plot, both dampers, log k)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(results), 1, figsize=(8, 2.6 * len(results)), squeeze=False)
    for ax, (name, lim) in zip(axes[:, 0], results.items()):
        t = np.asarray(lim["times"]) * 1e3
        K = np.asarray(lim["k"])
        for d in range(K.shape[1]):
            ax.step(t, K[:, d], where="post", label=f"damper {d + 1}")
        ax.set_yscale("log")
        ax.set_ylabel("k [N m s/rad]")
        ax.set_title(f"{name}: the limit's k(t), intervals of {lim['interval_s'] * 1e3:g} ms",
                     fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    ax.set_xlabel("t [ms]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_all(out_dir, rig, results=None) -> list:
    """limit_gradient_check.png (``gradient_check`` of the Rig ``rig``, the
    bundled nominal in ``mrdrive limit --figures``) and, with ``results``
    ({rig name: LimitResult dict}), limit_convergence.png and
    limit_schedule.png.  Returns (paths, the gradient check)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    chk = gradient_check(rig)
    paths = [out / "limit_gradient_check.png"]
    gradient_check_png(chk, paths[0])
    if results:
        paths += [out / "limit_convergence.png", out / "limit_schedule.png"]
        convergence_png(results, paths[1])
        schedule_png(results, paths[2])
    return paths, chk
