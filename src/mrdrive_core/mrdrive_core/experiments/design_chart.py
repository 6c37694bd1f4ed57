"""The design chart a lab would use: the limit of semi-active control over
actuator lag x ring inertia, both rigs (issue 13, deliverable 5).

For each rig, ring inertia J (the identified bound, ``identification.
RING_CAP_KGM2`` = 0.02 kg m^2 per ring, and twice it) and actuator lag
(0.5-10 ms): the limit (``optimal.limit``, intervals as long as the
lag), the paper's laws on that J (the better of eq. 9 / eq. 10, at the
rig's lag) and the reference, the better of the paper's laws on the rig as
it is.  ``causal`` is a hook for a causal law's result on a variant
(``callable(rig) -> dynamic % or None``), so a feedback law can be added as
a column.  The verdict names, per rig, the cheapest cases that get 10
points below the reference.

Units: lag in s (ms in the table), inertia in kg m^2, measures in %.
"""
from __future__ import annotations

from typing import Callable, Optional

from .closed_loop import Comparison, compare
from .identification.unknowns import RING_CAP_KGM2
from ..optimal.limit import LimitSettings, rig_variant
from .limit_runs import limits_for

#: actuator lags of the chart [s]
LAGS_S = (0.5e-3, 1e-3, 2e-3, 5e-3, 10e-3)
#: ring inertias of the chart [kg m^2]: the identified bound and twice it
INERTIAS_KGM2 = (RING_CAP_KGM2, 2 * RING_CAP_KGM2)
#: start of the chart's optimisations (the time-domain best constant; on the
#: rigs as they are it ends within 0.1 point of the best of four starts)
CHART_STARTS = ("best-constant",)
#: the target: points below the better of the paper's laws
TARGET_POINTS = 10.0


def best_law(comparison: Comparison) -> tuple[str, float]:
    """(mode, dynamic %) of the better of eq. 9 / eq. 10 in a Comparison."""
    m = comparison.modes
    return min(((k, m[k].dynamic_percent_of_off) for k in ("passive", "semi-active")),
               key=lambda kv: kv[1])


def feedback_percent(rig) -> float:
    """The feedback law's dynamic % of off on a rig (variant): ``compare``
    of off and feedback (the law designed for that rig's lag and rings,
    its gains from the rig's control keys). The chart's ``causal`` column."""
    return compare(rig, modes=("off", "feedback")).modes["feedback"].dynamic_percent_of_off


def _feedback_case(case) -> dict:
    rig, lag, J = case
    return {"rig": rig.name, "lag_s": lag, "ring_inertia_kgm2": J,
            "feedback_percent": feedback_percent(rig_variant(rig, lag, J))}


def feedback_grid(rigs, lags_s=LAGS_S, inertias_kgm2=INERTIAS_KGM2,
                  workers: int = 2, scheduler: str | None = None) -> list[dict]:
    """The feedback law over the chart's grid of the Rigs ``rigs`` (no limit
    computed): rows {rig, lag_s, ring_inertia_kgm2, feedback_percent},
    through ``sweep.map_parallel`` (``workers`` processes or the Dask cluster
    of ``scheduler``; the Rigs travel to the workers pickled)."""
    from .sweep import map_parallel

    cases = [(r, lag, J) for r in rigs for J in inertias_kgm2 for lag in lags_s]
    return map_parallel(_feedback_case, cases, workers, label="feedback grid runs",
                        scheduler=scheduler)


def design_chart(rigs, lags_s=LAGS_S, inertias_kgm2=INERTIAS_KGM2,
                 causal: Optional[Callable] = None, workers: int = 2,
                 refresh: bool = False, log=None, max_iter: int = 300,
                 starts=CHART_STARTS, scheduler: str | None = None) -> dict:
    """The chart of the Rigs ``rigs``: rows [{rig, ring_inertia_kgm2, lag_s, limit_percent,
    laws_percent, laws_mode, reference_percent, gap_points (below the rig's
    laws), gap_same_rings_points (below the laws with the same rings),
    causal_percent, peaks_over_mn}] and the verdict lines (all limits
    cached, ``limits_for``: computed on ``workers`` processes or the Dask
    cluster of ``scheduler``)."""
    say = log or (lambda msg: None)
    cases, keys = [], []
    for rig in rigs:
        for J in inertias_kgm2:
            for lag in lags_s:
                cases.append((rig, LimitSettings(lag_s=lag, ring_inertia_kgm2=J,
                                                 max_iter=max_iter, starts=tuple(starts))))
                keys.append((rig, J, lag))
    lims = limits_for(cases, workers=workers, refresh=refresh, log=say,
                      scheduler=scheduler)
    laws = {}
    rows = []
    for (rig, J, lag), lim in zip(keys, lims):
        if (rig.name, None) not in laws:
            say(f"{rig.name}: the paper's laws on the rig as it is ...")
            laws[(rig.name, None)] = best_law(compare(rig))
        if (rig.name, J) not in laws:
            say(f"{rig.name}: the paper's laws with rings of {J:g} kg m^2 ...")
            laws[(rig.name, J)] = best_law(compare(rig_variant(rig, None, J)))
        ref = laws[(rig.name, None)][1]
        cp = causal(rig_variant(rig, lag, J)) if causal is not None else None
        rows.append({"rig": rig.name, "ring_inertia_kgm2": J, "lag_s": lag,
                     "limit_percent": lim.dynamic_percent_of_off,
                     "laws_mode": laws[(rig.name, J)][0],
                     "laws_percent": laws[(rig.name, J)][1],
                     "reference_percent": ref,
                     "gap_points": ref - lim.dynamic_percent_of_off,
                     "gap_same_rings_points": (laws[(rig.name, J)][1]
                                               - lim.dynamic_percent_of_off),
                     "causal_percent": cp, "peaks_over_mn": lim.peaks_over_mn,
                     "iterations": lim.iterations})
    return {"rows": rows, "verdict": verdict(rows), "target_points": TARGET_POINTS,
            "lags_s": list(lags_s), "inertias_kgm2": list(inertias_kgm2)}


def verdict(rows) -> list[str]:
    """Per rig: what it takes to get TARGET_POINTS below the paper's laws."""
    out = []
    for name in dict.fromkeys(r["rig"] for r in rows):
        mine = [r for r in rows if r["rig"] == name]
        ok = [r for r in mine if r["gap_points"] >= TARGET_POINTS]
        ref = mine[0]["reference_percent"]
        best = max(mine, key=lambda r: r["gap_points"])
        if not ok:
            out.append(f"{name}: no case reaches {TARGET_POINTS:g} points below the paper's "
                       f"laws ({ref:.1f} %); the best is {best['gap_points']:.1f} points "
                       f"(lag {best['lag_s'] * 1e3:g} ms, rings {best['ring_inertia_kgm2']:g} "
                       f"kg m^2: {best['limit_percent']:.1f} %)")
            continue
        parts = []
        for J in dict.fromkeys(r["ring_inertia_kgm2"] for r in mine):
            okJ = [r for r in ok if r["ring_inertia_kgm2"] == J]
            if okJ:
                r = max(okJ, key=lambda r: r["lag_s"])
                parts.append(f"rings {J:g} kg m^2: lag <= {r['lag_s'] * 1e3:g} ms "
                             f"({r['limit_percent']:.1f} %)")
            else:
                parts.append(f"rings {J:g} kg m^2: not reached (best "
                             f"{max(x['gap_points'] for x in mine if x['ring_inertia_kgm2'] == J):.1f}"
                             " points)")
        out.append(f"{name}: {TARGET_POINTS:g} points below the paper's laws ({ref:.1f} %) "
                   "needs " + "; ".join(parts))
        same = [r for r in mine if r["gap_same_rings_points"] >= TARGET_POINTS]
        for J in dict.fromkeys(r["ring_inertia_kgm2"] for r in mine):
            okJ = [r for r in same if r["ring_inertia_kgm2"] == J]
            lawJ = next(r["laws_percent"] for r in mine if r["ring_inertia_kgm2"] == J)
            txt = (f"lag <= {max(r['lag_s'] for r in okJ) * 1e3:g} ms" if okJ
                   else "no lag of the chart")
            out.append(f"{name}: {TARGET_POINTS:g} points below the laws with the same "
                       f"rings {J:g} kg m^2 ({lawJ:.1f} %): {txt}")
    return out


def chart_png(chart: dict, path) -> None:
    """The limit over the lag, one line per ring inertia, one panel per rig,
    the paper's laws and the 10-point target as horizontal lines (PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = chart["rows"]
    rigs = list(dict.fromkeys(r["rig"] for r in rows))
    fig, axes = plt.subplots(1, len(rigs), figsize=(5.2 * len(rigs), 4.0), squeeze=False)
    for ax, name in zip(axes[0], rigs):
        mine = [r for r in rows if r["rig"] == name]
        ref = mine[0]["reference_percent"]
        for J in dict.fromkeys(r["ring_inertia_kgm2"] for r in mine):
            rr = sorted((r for r in mine if r["ring_inertia_kgm2"] == J),
                        key=lambda r: r["lag_s"])
            ax.plot([r["lag_s"] * 1e3 for r in rr], [r["limit_percent"] for r in rr],
                    "o-", label=f"limit, rings {J:g} kg m$^2$")
            if any(r["causal_percent"] is not None for r in rr):
                ax.plot([r["lag_s"] * 1e3 for r in rr],
                        [r["causal_percent"] for r in rr], "s--",
                        label=f"causal law, rings {J:g}")
            ax.axhline(rr[0]["laws_percent"], ls=":", lw=1,
                       color=ax.lines[-1].get_color(),
                       label=f"paper's best law, rings {J:g}")
        ax.axhline(ref, color="k", lw=1, label="paper's best law (rig)")
        ax.axhline(ref - chart["target_points"], color="r", lw=1, ls="--",
                   label=f"{chart['target_points']:g} points below")
        ax.set_xscale("log")
        ax.set_xlabel("actuator lag = schedule interval [ms]")
        ax.set_ylabel("dynamic RMS, % of uncontrolled")
        ax.set_title(name)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6.5, loc="center right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
