"""The feedback law measured: tuning runs, candidates, robustness.

* ``tuning_rig(rig, load_phase_rad)``: the same rig with the tool's steps
  at another initial phase (``phases.TUNING_PHASES``); gains are tuned on
  these runs only, never on phase 0 or a scored phase
  (``phases.SCORE_PHASES``).  The supply's switch-on phase is not varied:
  the motor is invariant to it (``experiments.phases``).
* ``score(rig, gains)``: one closed-loop start-up of the feedback law,
  the paper's dynamic RMS measure (% of the uncontrolled run, window 0-1 s)
  and the dynamic peaks per segment over Mn.
* ``tune(rig, grid)``: the gains of a grid that minimise the mean measure
  over the tuning runs.
* ``robustness(rig)``: the law against the true plant with its internal
  model off (stiffnesses x0.8 / x1.2, damping x0.3 / x3), with speeds read
  like an encoder at the control rate plus noise, and with extra delay;
  each case: stable (bounded), dynamic % and peaks against passive.

Units: SI; k in N m s/rad, phases in rad, delays in s.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np

from ..analysis.measures import WINDOW_S
from ..control import feedback as _fb
from ..control.controllers import Controller, control_setup
from ..model.hybrid import modal_line
from ..plant import plant as _plant
from .closed_loop import summarise
from .phases import TUNING_PHASES, load_phase_rig   # TUNING_PHASES: the tuning runs' [rad]


def tuning_rig(rig, load_phase_rad: float):
    """``rig`` with the tool's steps at ``load_phase_rad`` [rad] (load key
    ``phase_rad``, docs/models.md): a tuning run."""
    return load_phase_rig(rig, load_phase_rad)


def percent_and_peaks(rig, off, res) -> tuple[float, dict]:
    """(dynamic % of ``off``, {segment: dynamic peak / Mn}) of the run ``res``
    of a Rig (the paper's measure, ``closed_loop.summarise``)."""
    m = summarise(rig, {"off": off, "x": res}).modes["x"]
    return (float(m.dynamic_percent_of_off),
            {n: float(s.peak_dynamic_over_mn) for n, s in m.segments.items()})


@dataclass
class Runner:
    """Runs of one rig sharing its uncontrolled run (``off``) and set-up."""

    rig: object
    duration_s: float = WINDOW_S

    def __post_init__(self):
        self.off = _plant.simulate(self.rig, duration_s=self.duration_s)
        self._line = None
        self._setup = None

    @property
    def setup(self):
        """The rig's ControlSetup (eq. 9 and 10), built on first use."""
        if self._setup is None:
            self._setup = control_setup(self.rig)
        return self._setup

    @property
    def line(self):
        if self._line is None:
            self._line = modal_line(self.rig)
        return self._line

    def run(self, controller):
        """(dynamic % of off, {segment: dynamic peak / Mn}, Trace)."""
        res = _plant.simulate(self.rig, duration_s=self.duration_s, controller=controller)
        pct, peaks = percent_and_peaks(self.rig, self.off, res)
        return pct, peaks, res

    def feedback(self, gains=None, line=None):
        """A fresh batch Controller of mode feedback (observer on ``line``)."""
        d = _fb.rig_design(self.rig, gains, line=line if line is not None else self.line)
        return Controller(self.setup if d.gains.law == "spectral" else None, "feedback",
                          design=d)


def score(rig, gains=None, duration_s: float = WINDOW_S):
    """(dynamic % of off, peaks) of the feedback law on ``rig``."""
    r = Runner(rig, duration_s)
    pct, peaks, _ = r.run(r.feedback(gains))
    return pct, peaks


def tune(rig, grid: dict, base=None, phases=TUNING_PHASES, duration_s: float = WINDOW_S):
    """Grid search of FeedbackGains fields on the tuning runs of ``rig``.

    grid : {field: values}; base : FeedbackGains the grid modifies.
    Returns (best FeedbackGains, [(dict of fields, mean %, [% per run])]).
    """
    base = base or _fb.FeedbackGains()
    runners = [Runner(tuning_rig(rig, b), duration_s) for b in phases]
    rows = []
    keys = list(grid)
    for values in itertools.product(*(grid[k] for k in keys)):
        g = replace(base, **dict(zip(keys, values)))
        pcts = [r.run(r.feedback(g))[0] for r in runners]
        rows.append((dict(zip(keys, values)), float(np.mean(pcts)), pcts))
    best = min(rows, key=lambda row: row[1])
    return replace(base, **best[0]), rows


#: the grids of ``tuning_table`` per law (the rig's law's)
TUNING_GRIDS = {"tuned": {"kappa": (0.3, 0.35, 0.4, 0.45), "beta": (0.6, 0.8, 1.0)},
                "spectral": {"beta": (0.3, 0.6, 0.8, 1.0)}}


def tuning_table(rig, grid: dict | None = None, delay_s: float = 0.005,
                 phases=TUNING_PHASES, duration_s: float = WINDOW_S) -> dict:
    """The tuning runs of ``rig`` over a grid of its law's gains: per grid
    point the dynamic % of each tuning run without and with ``delay_s``
    extra delay, next to passive's on the same run.

    The rule the rigs' gains follow (docs/control.md section 9): the grid
    point with the lowest mean % among those that stay below passive with
    the extra delay on every tuning run ("chosen").
    """
    base = _fb.gains_from_rig(rig)
    grid = grid or TUNING_GRIDS.get(base.law, {})
    runners = [Runner(tuning_rig(rig, b), duration_s) for b in phases]
    passive = []
    for r in runners:
        kp = r.setup.passive.k.copy()
        passive.append(r.run(lambda s, kp=kp: kp)[0])
    keys = list(grid)
    rows = []
    for values in itertools.product(*(grid[k] for k in keys)):
        g = replace(base, **dict(zip(keys, values)))
        plain, late = [], []
        for r in runners:
            plain.append(r.run(r.feedback(g))[0])
            late.append(r.run(Degraded(r.feedback(g), None, int(round(delay_s / 1e-3)),
                                       k0=np.asarray(r.setup.k_min)))[0])
        rows.append({"gains": dict(zip(keys, values)), "percent": plain,
                     "percent_delayed": late, "mean": float(np.mean(plain)),
                     "robust": bool(all(x <= p for x, p in zip(late, passive)))})
    ok = [row for row in rows if row["robust"]] or rows
    chosen = min(ok, key=lambda row: row["mean"])
    return {"rig": rig.name, "law": base.law, "phases": [float(p) for p in phases],
            "delay_s": delay_s, "passive": passive, "rows": rows, "chosen": chosen["gains"]}


#: the candidate laws compared in docs/control.md section 9, each at the
#: best point of its grid on the tuning runs of both rigs
CANDIDATES = {
    "clipped LQR (r = 1e-2)": _fb.FeedbackGains(law="lqr", lqr_r=1e-2),
    "modal skyhook 1-2 (c = 10)": _fb.FeedbackGains(law="skyhook", c=(10.0, 10.0)),
    "modal skyhook 1-2 (c = 20)": _fb.FeedbackGains(law="skyhook", c=(20.0, 20.0)),
    "energy rate, bang-bang k_min/k_max": _fb.FeedbackGains(law="energy"),
    "phased: energy rate, then rings locked (slip <= 0.05)":
        _fb.FeedbackGains(law="phased", slip_on=0.05),
    "Lanchester-tuned, no switching (kappa = 0.6)": _fb.FeedbackGains(kappa=0.6, beta=0.0),
    "tuned: Lanchester level switched by the energy rate (0.35, 1)":
        _fb.FeedbackGains(kappa=0.35, beta=1.0),
    "spectral: eq. 9 switched by the energy rate (beta = 0.6)":
        _fb.FeedbackGains(law="spectral", beta=0.6),
    "spectral (beta = 1)": _fb.FeedbackGains(law="spectral", beta=1.0),
}


def candidates(rig, specs: dict | None = None, duration_s: float = WINDOW_S) -> dict:
    """{name: (dynamic %, peaks)} of several FeedbackGains on ``rig``
    (default ``CANDIDATES``) and of passive (eq. 10)."""
    r = Runner(rig, duration_s)
    kp = r.setup.passive.k.copy()
    out = {"passive (eq. 10)": r.run(lambda s: kp)[:2]}
    out.update({name: r.run(r.feedback(g))[:2] for name, g in (specs or CANDIDATES).items()})
    return out


# ---------------------------------------------------------------------------
# robustness (deliverable 6)
# ---------------------------------------------------------------------------
def perturbed_line(line, stiffness: float = 1.0, damping: float = 1.0):
    """The observer's model with its stiffnesses times ``stiffness`` (the
    natural frequencies times its square root) and its damping matrix times
    ``damping``."""
    return replace(line, K=line.K * stiffness, C=line.C * damping,
                   omega=line.omega * np.sqrt(stiffness))


class Encoder:
    """Speeds as a rig reads them: the angle of each cross-section counted by
    an encoder of ``counts_per_rev`` counts and differenced over the control
    period, times (1 + noise) with Gaussian noise of relative std
    ``noise`` (seeded).  The angle is the trapezoidal integral of the true
    speeds between calls (every call one period ``period_s`` apart)."""

    def __init__(self, counts_per_rev: int = 2048, noise: float = 1e-3,
                 period_s: float = 1e-3, seed: int = 0):
        self.step = 2.0 * np.pi / float(counts_per_rev)
        self.noise = float(noise)
        self.T = float(period_s)
        self.rng = np.random.default_rng(seed)
        self.theta = None

    def read(self, speeds, rings):
        w = np.concatenate([np.asarray(speeds, float), np.asarray(rings, float)])
        if self.theta is None:
            self.theta, self.prev_w, self.prev_count = np.zeros_like(w), w, np.zeros_like(w)
        self.theta = self.theta + 0.5 * self.T * (w + self.prev_w)
        self.prev_w = w
        count = np.floor(self.theta / self.step)
        meas = (count - self.prev_count) * self.step / self.T
        self.prev_count = count
        meas = meas * (1.0 + self.noise * self.rng.standard_normal(meas.shape))
        n = len(np.asarray(speeds))
        return meas[:n], meas[n:]


class Degraded:
    """``callable(Sample) -> k``: a controller behind an encoder (or exact
    speeds) and an extra delay of ``delay_steps`` control periods (the held
    command before the first delayed one: ``k0``)."""

    def __init__(self, ctrl, encoder: Encoder | None = None, delay_steps: int = 0, k0=None):
        self.ctrl, self.encoder = ctrl, encoder
        self.queue = [k0] * int(delay_steps)

    def __call__(self, sample):
        s = sample
        if self.encoder is not None:
            sp, ri = self.encoder.read(sample.sensor_speeds, sample.ring_speeds)
            s = _fb.Measured(sample.t, sample.sensor_names, sp, ri)
        k = self.ctrl(s)
        if not self.queue:
            return k
        self.queue.append(k)
        return self.queue.pop(0)


#: the robustness cases: (name, stiffness factor, damping factor, encoder, delay [s])
ROBUSTNESS_CASES = (
    ("nominal model", 1.0, 1.0, False, 0.0),
    ("stiffness x0.8", 0.8, 1.0, False, 0.0),
    ("stiffness x1.2", 1.2, 1.0, False, 0.0),
    ("damping x0.3", 1.0, 0.3, False, 0.0),
    ("damping x3", 1.0, 3.0, False, 0.0),
    ("encoder 2048 + 0.1 % noise", 1.0, 1.0, True, 0.0),
    ("extra delay 5 ms", 1.0, 1.0, False, 0.005),
    ("all: x0.8, x0.3, encoder, 5 ms", 0.8, 0.3, True, 0.005),
)


def bounded(res, factor: float = 10.0) -> bool:
    """True when the run stayed finite and its speeds within ``factor``
    times the synchronous speed (no blow-up)."""
    sp = np.asarray(res.sensor_speeds)
    ri = np.asarray(res.ring_speeds)
    lim = factor * 2.0 * np.pi * 60.0
    return bool(np.all(np.isfinite(sp)) and np.all(np.isfinite(ri))
                and np.max(np.abs(sp)) < lim and np.max(np.abs(ri)) < lim)


def _robustness_case(task) -> dict:
    """One case of ``robustness`` (the task tuple travels to the worker)."""
    r, p_peaks, p_pct, gains, case, counts_per_rev, noise, period_s, controller = task
    name, fk, fc, enc, delay = case
    line = perturbed_line(r.line, fk, fc)
    law = (r.feedback(gains, line=line) if controller is None
           else controller(r.rig, line, delay))
    ctrl = Degraded(law,
                    Encoder(counts_per_rev, noise, period_s) if enc else None,
                    int(round(delay / period_s)), k0=np.asarray(r.setup.k_min))
    pct, peaks, res = r.run(ctrl)
    ok = bounded(res)
    ratio = max(peaks[n] / p_peaks[n] for n in peaks)
    return {"name": name, "stiffness": fk, "damping": fc, "encoder": bool(enc),
            "delay_s": delay, "stable": ok, "dynamic_percent_of_off": pct, "peaks": peaks,
            "peak_ratio_to_passive": ratio,
            "not_worse_than_passive": bool(ok and pct <= p_pct),
            "peaks_not_higher": bool(ratio <= 1.0)}


def robustness(rig, gains=None, cases=ROBUSTNESS_CASES, duration_s: float = WINDOW_S,
               counts_per_rev: int = 2048, noise: float = 1e-3, period_s: float = 1e-3,
               controller=None, workers: int = 1, scheduler: str | None = None):
    """Each case of ``cases`` against the true plant, and passive (eq. 10).

    Returns {"rig", "passive": {"dynamic_percent_of_off", "peaks"}, "cases":
    [{name, stiffness, damping, encoder, delay_s, stable,
    dynamic_percent_of_off, peaks, peak_ratio_to_passive,
    not_worse_than_passive, peaks_not_higher}]}: "not worse" = stable and a
    dynamic % at most passive's; "peaks not higher" = every segment's
    dynamic peak at most passive's; peak_ratio = the largest segment peak
    over passive's same segment peak.  ``controller(rig, line, delay_s)``:
    the law under test built on the (perturbed) hybrid ``line``, told the
    case's extra delay [s] (it may ignore it; default: the feedback law of
    ``gains``, which does).  The cases run through ``sweep.map_parallel``:
    ``workers`` processes (default 1: in this process, so ``controller``
    may be any callable; more, or a Dask ``scheduler``: it must pickle).
    """
    r = Runner(rig, duration_s)
    setup = r.setup
    kp = setup.passive.k.copy()
    p_pct, p_peaks, _ = r.run(lambda s: kp)
    _ = r.line          # the observer's line built once, then pickled with the Runner
    from .sweep import map_parallel
    tasks = [(r, p_peaks, p_pct, gains, tuple(c), counts_per_rev, noise, period_s,
              controller) for c in cases]
    rows = map_parallel(_robustness_case, tasks, workers, label="robustness runs",
                        scheduler=scheduler)
    return {"rig": r.rig.name, "passive": {"dynamic_percent_of_off": p_pct, "peaks": p_peaks},
            "cases": rows}
