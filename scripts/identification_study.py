"""The measure study behind docs/identification.md: how the paper's measure
reads on the identified and the assumed rigs, and how much its choices move
the four reductions.

Run (from the worktree, after ``source scripts/env.sh``):

    python scripts/identification_study.py [--json]

For each rig (nominal, reverse, nominal_assumed, reverse_assumed) one 2.5 s
start-up per mode (off, passive eq. 10, semi-active eq. 9, hybrid plant,
2 kHz) and the pooled reductions of the three segments, % of off:

1. ``window``: the dynamic, total and resonant RMS for window ends 0.6-2.5 s
   (the window is cut before filtering), the dynamic RMS with the
   quasi-static cut-off at f1/8 and f1/2 instead of f1/4, and the mean of
   the three per-segment percentages instead of the pooled RMS;
2. ``floors`` (window 0-1 s, the uncontrolled run): the share of the
   quasi-static (low-pass) torque in the total RMS, i.e. what even a perfect
   damper would leave of the total, and the static-response part of the
   dynamic RMS (what remains of it if every resonance were removed);
3. ``sampling``: the dynamic reduction from 1 kHz records (the node graph's
   drive_state rate, ``mrdrive run``) against the 2 kHz ones (``mrdrive
   compare``).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for sub in ("src/mrdrive_core", "scripts"):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

import numpy as np  # noqa: E402

from mrdrive_core.analysis import measures as ms  # noqa: E402
from mrdrive_core.control.controllers import control_setup  # noqa: E402
from mrdrive_core.experiments import closed_loop  # noqa: E402
from mrdrive_core.model.lines import build_line, first_elastic_hz  # noqa: E402
from mrdrive_core.model.rig import load_rig  # noqa: E402

RIGS = ("nominal", "reverse", "nominal_assumed", "reverse_assumed")
ENDS = (0.6, 0.8, 1.0, 1.25, 1.5, 2.0, 2.5)
CONTROLLED = ("passive", "semi-active")


def _pct(x, ref):
    return float(100 * ms.rms(x) / ms.rms(ref))


def study_rig(name: str, duration: float = 2.5) -> dict:
    rig = load_rig(name)
    setup = control_setup(rig)
    line = build_line(rig, "hybrid")
    f1 = first_elastic_hz(line)
    runs = {m: closed_loop.run_mode(rig, m, duration_s=duration, setup=setup)[0]
            for m in closed_loop.DEFAULT_LAWS}
    off = runs["off"]
    out = {"rig": name, "k_passive": setup.passive.k.tolist(), "window": {}}
    for te in ENDS:
        row = {}
        p0 = ms.paper_parts(off, te, line)
        for m in CONTROLLED:
            p = ms.paper_parts(runs[m], te, line)
            d = {"dynamic": _pct(p["dynamic"], p0["dynamic"]),
                 "total": _pct(p["total"], p0["total"]),
                 "resonant": _pct(p["resonant"], p0["resonant"]),
                 "mean_of_segments": float(np.mean(
                     [_pct(p["dynamic"][:, i], p0["dynamic"][:, i])
                      for i in range(p["dynamic"].shape[1])]))}
            for frac in (0.125, 0.5):
                D = ms.dynamic_in_window(runs[m].t, runs[m].segment_torques, frac * f1, te)
                D0 = ms.dynamic_in_window(off.t, off.segment_torques, frac * f1, te)
                d[f"dynamic_fc_{frac:g}_f1"] = _pct(D, D0)
            row[m] = d
        out["window"][f"{te:g}"] = row
    p0 = ms.paper_parts(off, ms.WINDOW_S, line)
    qs = p0["total"] - p0["dynamic"]
    static = p0["total"] - p0["resonant"]
    out["floors"] = {"quasi_static_share_of_total_percent": _pct(qs, p0["total"]),
                     "static_part_of_dynamic_percent": _pct(static - qs, p0["dynamic"])}
    samp = {}
    for rate in (1000.0, 2000.0):
        cmp = closed_loop.compare(rig, duration_s=ms.WINDOW_S, setup=setup,
                                  output_rate_hz=rate)
        samp[f"{rate:g}"] = {m: cmp.modes[m].dynamic_percent_of_off for m in CONTROLLED}
    out["sampling"] = samp
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rigs", nargs="+", default=list(RIGS))
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    res = [study_rig(n) for n in a.rigs]
    if a.json:
        print(json.dumps(res, indent=1))
        return 0
    for r in res:
        print(f"\n{r['rig']}: eq. 10 k = {np.round(r['k_passive'], 3).tolist()}")
        print("  end [s]  | passive: dyn / total / resonant / fc f1/8 / fc f1/2 / mean of "
              "segments | semi-active: the same")
        for te, row in r["window"].items():
            cells = []
            for m in CONTROLLED:
                d = row[m]
                cells.append(" / ".join(f"{d[k]:.1f}" for k in (
                    "dynamic", "total", "resonant", "dynamic_fc_0.125_f1", "dynamic_fc_0.5_f1",
                    "mean_of_segments")))
            print(f"  {te:>7}  | " + " | ".join(cells))
        f = r["floors"]
        print(f"  floors (0-1 s, off): quasi-static share of the total RMS "
              f"{f['quasi_static_share_of_total_percent']:.1f} %, static part of the "
              f"dynamic RMS {f['static_part_of_dynamic_percent']:.1f} %")
        s = r["sampling"]
        print("  sampling: dynamic % at 1 kHz " + ", ".join(f"{m} {s['1000'][m]:.2f}"
                                                       for m in CONTROLLED)
              + "; at 2 kHz " + ", ".join(f"{m} {s['2000'][m]:.2f}" for m in CONTROLLED))
    return 0


if __name__ == "__main__":
    sys.exit(main())
