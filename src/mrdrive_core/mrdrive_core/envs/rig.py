"""``mrdrive/Rig-v0``: the rig's start-up as a Gymnasium environment.

One episode is the paper's window, the 1 s start-up from switch-on that
``compare`` measures, integrated by the batch core's plant
(``plant.ClosedLoop``: the loop of ``plant.simulate``, same step, same
rows), one action per ``action_every`` control periods.

Observation (float64, ``RigEnv.observation_names``): what the rig measures,
``[t, sensor speeds..., ring speeds..., (segment torques...)]``: the time
since switch-on [s], the absolute speed of each measured cross-section and
of each damper's free ring [rad/s] and, with ``torque_meters=True``, the
elastic torque of each named segment [N m] (the torque meters).

Action: k per damper [N m s/rad] in ``Box(k_min, k_max)`` (the device
range), held for ``action_every`` control periods of ``control_period_s``
(the command path of the plant: clipped to the range; the actuator lag
follows).

Reward: the negative increment of the paper's measure.  The measure M
(``analysis.measures``: RMS of the dynamic torques of the three segments
over [0, 1 s], % of the uncontrolled run) needs the whole window (its
quasi-static part is a zero-phase filter), so each step's reward is the
negative increment of its causal running estimate

    Phi_i = 100 sqrt(sum over the rows so far and the segments of d^2 / (N_W n_s)) / R_off

(d = T minus the same Butterworth low-pass run forward only; N_W the
window's rows, n_s the segments, R_off the pooled dynamic RMS of the
uncontrolled run of this episode's draw), and the last step's reward
closes the sum on the exact figure: r_i = Phi_{i-1} - Phi_i, r_last =
Phi_{last-1} - M, Phi_0 = 0 (d = 0 at standstill).  Hence

    return = -M,   dynamic RMS % of off = -return

(up to the rounding of the sum, ~1e-12), and ``info["dynamic_percent_of_off"]``
of the last step is M as ``compare`` computes it (``paper_parts`` /
``paper_summary`` on the episode's Trace).

Reset: ``reset(seed=...)`` draws from the environment's generator, in this
order, the tool's load phase phi ~ U[0, 2 pi) (eq. 12's steps
sgn(sin(k theta_r + phi)); ``load_phase=<rad>`` fixes it, 0 is the paper's
and ``compare``'s run) and, with ``variations`` (``Variations``: the cases
of ``experiments.feedback_study.ROBUSTNESS_CASES``), the plant's stiffness
factor ~ U[0.8, 1.2], its damping factor ~ log-U[0.3, 3], an extra command
delay ~ U{0, ..., 5 ms / step} and the seed of an encoder read-out of the
speeds (2048 counts/rev, 0.1 % noise).  ``options`` of ``reset`` override
a draw: ``load_phase_rad``, ``stiffness``, ``damping``, ``delay_steps``,
``encoder_seed`` (-1: exact speeds); ``NOMINAL_DRAW`` is ``compare``'s run.

Units: SI (s, rad/s, N m, N m s/rad).
"""
from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, replace

import gymnasium
import numba
import numpy as np
from gymnasium import spaces

from ..analysis.measures import WINDOW_S, paper_parts, paper_summary, rms
from ..experiments.feedback_study import ROBUSTNESS_CASES, Encoder, perturbed_line
from ..model.lines import first_elastic_hz
from ..model.rig import Rig, load_rig
from ..plant import _kernels
from ..plant import plant as _plant
from ..plant.cache import cached_line
from ..plant.load import LoadParams

#: row rate of the episode's record [Hz] (the measure's samples: compare's RMS
#: rows; compare's default rows are every integrator step, for the peaks)
OUTPUT_RATE_HZ = 2000.0
#: the keys ``reset(options=...)`` takes
RESET_OPTIONS = ("load_phase_rad", "stiffness", "damping", "delay_steps", "encoder_seed")
#: the draw of the nominal plant and exact speeds at load phase 0 (``compare``'s run)
NOMINAL_DRAW = {"load_phase_rad": 0.0, "stiffness": 1.0, "damping": 1.0, "delay_steps": 0,
                "encoder_seed": -1}
#: the figures of ``paper_summary`` in the last step's info [%]
FINAL_INFO = ("dynamic_percent_of_off", "total_percent_of_off",
              "dynamic_startup_percent_of_off", "dynamic_steady_percent_of_off")
#: the opt-in larger RK4 step of ``integration_step_s`` [s]: the largest dividing
#: the 0.5 ms output period below the rigs' stability limit (docs/gym.md: its error)
STEP_FAST_S = 1.0 / 6000.0
#: plants and uncontrolled references kept per draw (LRU)
PLANTS_KEPT, REFERENCES_KEPT = 4, 64


def _case_range(column: int) -> tuple[float, float]:
    vals = [case[column] for case in ROBUSTNESS_CASES]
    return float(min(vals)), float(max(vals))


@dataclass(frozen=True)
class Variations:
    """What ``reset`` draws besides the load phase (the robustness study's
    cases, ``feedback_study.ROBUSTNESS_CASES``, as ranges).

    stiffness : (lo, hi) factor on the plant line's stiffnesses, uniform [-].
    damping : (lo, hi) factor on its damping matrix, log-uniform [-].
    delay_s : largest extra delay of the commands [s], uniform over the
        whole env steps 0 ... delay_s (the held command before the first
        delayed one: k_min).
    encoder_counts : counts per revolution of the encoder read-out of the
        speeds (``feedback_study.Encoder``); None: exact speeds.
    encoder_noise : its relative Gaussian noise [-].
    """

    stiffness: tuple = _case_range(1)
    damping: tuple = _case_range(2)
    delay_s: float = _case_range(4)[1]
    encoder_counts: int | None = 2048
    encoder_noise: float = 1e-3

    def __post_init__(self):
        for name in ("stiffness", "damping"):
            lo, hi = getattr(self, name)
            if not 0.0 < lo <= hi:
                raise ValueError(f"variations.{name}: need 0 < lo <= hi, not ({lo}, {hi})")
        if not self.delay_s >= 0.0:
            raise ValueError(f"variations.delay_s: need >= 0 s, not {self.delay_s}")


@numba.njit(cache=True)
def _dynamic_squares(rows, start, stop, cols, sos, z):
    """Sum of d^2 over rows[start:stop] and the columns ``cols``: d = x -
    (2nd-order low-pass ``sos`` = [b0, b1, b2, 1, a1, a2] of x run forward,
    transposed direct form II, state ``z`` (n_cols, 2) updated in place)."""
    b0, b1, b2, a1, a2 = sos[0], sos[1], sos[2], sos[4], sos[5]
    acc = 0.0
    for i in range(start, stop):
        for j in range(cols.shape[0]):
            x = rows[i, cols[j]]
            y = b0 * x + z[j, 0]
            z[j, 0] = b1 * x - a1 * y + z[j, 1]
            z[j, 1] = b2 * x - a2 * y
            d = x - y
            acc += d * d
    return acc


def _check_choice(name, value, ok: bool, need: str):
    if not ok:
        raise ValueError(f"{name}: {need}, not {value!r}")


class RigEnv(gymnasium.Env):
    """The rig's 1 s start-up with k per damper as the action (module
    docstring: observation, action, reward, reset draws).

    Parameters (keywords of ``gymnasium.make("mrdrive/Rig-v0", ...)``)
    ----------
    rig : a rig name ("nominal", "reverse"), a YAML path or a loaded Rig.
    torque_meters : add the segment torques [N m] to the observation.
    action_every : control periods per action (a new k every N periods).
    control_period_s : the control period [s] (``simulate``'s, 1 ms).
    load_phase : "random" (drawn by ``reset``) or a fixed phase [rad].
    variations : False, True (``Variations()``) or a Variations.
    model : the plant's line, "hybrid" (eq. 8) or "fem" (eq. 5).
    integration_step_s : the plant's RK4 step [s]; None (the default):
        ``simulate``'s and ``compare``'s (the largest step <= 0.1 ms dividing
        the output and control periods), so an episode is their run to the
        bit.  A larger step is an opt-in approximation, faster in proportion
        (``STEP_FAST_S`` = 1/6 ms: 6 steps per 1 ms period instead of 10;
        its error against the default is measured in docs/gym.md); it must
        divide the 0.5 ms output period and the control period and stay
        below the plant's RK4 stability limit (``Plant.dt_stable``, 0.235 ms
        for the rig files).  The uncontrolled reference of
        the reward is run with the same step.
    render_mode : None only (nothing to render).
    """

    metadata = {"render_modes": []}

    def __init__(self, rig="nominal", *, torque_meters: bool = False, action_every: int = 1,
                 control_period_s: float = 1e-3, load_phase="random", variations=False,
                 model: str = "hybrid", integration_step_s=None, render_mode=None):
        _check_choice("render_mode", render_mode, render_mode is None, "this env renders nothing")
        _check_choice("action_every", action_every,
                      isinstance(action_every, (int, np.integer)) and action_every >= 1,
                      "a whole number >= 1 of control periods")
        _check_choice("control_period_s", control_period_s,
                      isinstance(control_period_s, (int, float)) and
                      1e-5 <= control_period_s <= WINDOW_S, "a period in [1e-5, 1] s")
        _check_choice("load_phase", load_phase,
                      load_phase == "random" or (isinstance(load_phase, (int, float))
                                                 and math.isfinite(load_phase)),
                      '"random" or a phase in rad')
        if variations is True:
            variations = Variations()
        _check_choice("variations", variations,
                      variations is False or variations is None or
                      isinstance(variations, Variations), "False, True or a Variations")
        _check_choice("model", model, model in ("hybrid", "fem"), '"hybrid" or "fem"')
        _check_choice("integration_step_s", integration_step_s,
                      integration_step_s is None or (
                          isinstance(integration_step_s, (int, float))
                          and not isinstance(integration_step_s, bool)
                          and 1e-6 <= integration_step_s <= 1.0 / OUTPUT_RATE_HZ),
                      "None or a step in [1e-6, 5e-4] s")
        self.rig = rig if isinstance(rig, Rig) else load_rig(rig)
        if not self.rig.dampers:
            raise ValueError(f"rig: {self.rig.name} has no MR dampers: nothing to act on")
        self.render_mode = None
        self.torque_meters = bool(torque_meters)
        self.action_every = int(action_every)
        self.control_period_s = float(control_period_s)
        self.step_s = self.action_every * self.control_period_s
        self.load_phase = load_phase
        self.variations = variations or None
        self.model = model
        self.integration_step_s = (None if integration_step_s is None
                                   else float(integration_step_s))
        self._line = cached_line(self.rig, model, None, 74)
        self._plants: OrderedDict = OrderedDict()
        self._refs: OrderedDict = OrderedDict()
        plant, _ = self._plant((0.0, 1.0, 1.0))
        h = self.integration_step_s
        if h is not None:
            for period, what in ((1.0 / OUTPUT_RATE_HZ, "the 0.5 ms output period"),
                                 (self.control_period_s, "the control period")):
                m = period / h
                _check_choice("integration_step_s", h, abs(m - round(m)) <= 1e-9 * m,
                              f"a step dividing {what}")
            _check_choice("integration_step_s", h, h <= plant.dt_stable,
                          f"a step <= the RK4 stability limit {plant.dt_stable:.3g} s")
        bank, sc = plant.bank, plant.schema
        self.k_min = np.asarray(bank.k_min, dtype=np.float64).copy()
        self.k_max = np.asarray(bank.k_max, dtype=np.float64).copy()
        self.action_space = spaces.Box(self.k_min, self.k_max, dtype=np.float64)
        groups = [("t", ("t",)), ("sensor_speeds", sc.sensor_names),
                  ("ring_speeds", sc.damper_names)]
        if self.torque_meters:
            groups.append(("segment_torques", sc.segment_names))
        self.observation_names = tuple(n if ch == "t" else f"{ch}[{n}]"
                                       for ch, names in groups for n in names)
        self._obs_cols = np.concatenate([np.atleast_1d(np.arange(sc.n_columns)[sc.columns(ch)])
                                         for ch, _ in groups])
        c = self._obs_cols       # a slice when the columns are contiguous (the schema's order)
        self._obs_slice = (slice(int(c[0]), int(c[-1]) + 1)
                           if np.array_equal(c, np.arange(c[0], c[-1] + 1)) else None)
        n_sp, n_ri = len(sc.sensor_names), len(sc.damper_names)
        self._sp = slice(1, 1 + n_sp)
        self._ri = slice(1 + n_sp, 1 + n_sp + n_ri)
        self._sp_cols, self._ri_cols = sc.columns("sensor_speeds"), sc.columns("ring_speeds")
        self._tcols = np.ascontiguousarray(np.arange(sc.n_columns)[sc.columns("segment_torques")])
        low = np.full(len(self._obs_cols), -np.inf)
        low[0] = 0.0
        self.observation_space = spaces.Box(low, np.full(len(self._obs_cols), np.inf),
                                            dtype=np.float64)
        self.segment_names = tuple(sc.segment_names)
        self._n_seg = len(self.segment_names)
        self._run = None
        self._z = np.zeros((self._n_seg, 2))

    # -- the plant of a draw ----------------------------------------------
    def _plant(self, key):
        """(Plant, its step dt [s]) of a draw key (phase, stiffness, damping),
        built once and kept (LRU)."""
        got = self._plants.get(key)
        if got is not None:
            self._plants.move_to_end(key)
            return got
        phase, fk, fc = key
        line = self._line if (fk, fc) == (1.0, 1.0) else perturbed_line(self._line, fk, fc)
        load = _plant.default_load(self.rig)
        if phase != 0.0:
            lp = replace(LoadParams.from_rig(self.rig), phase_rad=float(phase))
            load = replace(load, params=np.ascontiguousarray(lp.as_array(), dtype=float))
        plant = _plant.Plant(self.rig, model=self.model, line=line, load=load,
                             specialize=True)
        got = (plant, plant.dt)
        self._plants[key] = got
        if len(self._plants) > PLANTS_KEPT:
            self._plants.popitem(last=False)
        return got

    def _closed_loop(self, key, controlled: bool = True):
        plant, dt = self._plant(key)
        plant.reset()
        plant.dt = dt         # as simulate's fresh plant: the step chosen from it
        return _plant.ClosedLoop(plant, duration_s=WINDOW_S,
                                 control_period_s=self.control_period_s,
                                 output_rate_hz=OUTPUT_RATE_HZ, dt=self.integration_step_s,
                                 controlled=controlled)

    def _reference(self, key):
        """The uncontrolled run's ``paper_parts`` of a draw (kept, LRU)."""
        ref = self._refs.get(key)
        if ref is None:
            run = self._closed_loop(key, controlled=False)
            run.run_off()
            ref = paper_parts(run.trace(), WINDOW_S)
            self._refs[key] = ref
            if len(self._refs) > REFERENCES_KEPT:
                self._refs.popitem(last=False)
        else:
            self._refs.move_to_end(key)
        return ref

    # -- the draw -------------------------------------------------------------
    def _draw(self, options) -> dict:
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"reset options: unknown {', '.join(map(repr, unknown))}; "
                             f"valid: {', '.join(RESET_OPTIONS)}")
        rng = self.np_random
        phase = float(rng.uniform(0.0, 2.0 * math.pi))
        if self.load_phase != "random":
            phase = float(self.load_phase)
        draw = {"load_phase_rad": phase, "stiffness": 1.0, "damping": 1.0,
                "delay_steps": 0, "encoder_seed": -1}
        v = self.variations
        if v is not None:
            lo, hi = v.damping
            draw.update(stiffness=float(rng.uniform(*v.stiffness)),
                        damping=float(math.exp(rng.uniform(math.log(lo), math.log(hi)))),
                        delay_steps=int(rng.integers(0, int(v.delay_s / self.step_s + 1e-9) + 1)),
                        encoder_seed=(int(rng.integers(0, 2 ** 31 - 1))
                                      if v.encoder_counts else -1))
        for name, value in options.items():
            whole = name in ("delay_steps", "encoder_seed")
            lo, need = {"stiffness": (0.0, " > 0"), "damping": (0.0, " > 0"),
                        "delay_steps": (-1, " >= 0"), "encoder_seed": (-2, " >= -1")
                        }.get(name, (-math.inf, ""))
            ok = (isinstance(value, (int, float, np.integer, np.floating))
                  and math.isfinite(value) and value > lo
                  and (not whole or float(value).is_integer()))
            _check_choice(f"reset options: {name}", value, ok,
                          ("a whole number" if whole else "a finite number") + need)
            draw[name] = int(value) if whole else float(value)
        return draw

    # -- Gymnasium API ----------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        draw = self._draw(options)
        key = (draw["load_phase_rad"], draw["stiffness"], draw["damping"])
        ref = self._reference(key)
        self._ref = ref
        self._run = run = self._closed_loop(key)
        plant = run.plant
        self._fc = 0.25 * first_elastic_hz(plant.line)      # the trace's, the measure's
        from scipy.signal import butter

        self._sos = np.ascontiguousarray(
            butter(2, self._fc / (0.5 * OUTPUT_RATE_HZ), output="sos")[0], dtype=float)
        n_w = len(ref["t"])
        r_off = float(rms(ref["dynamic"]))
        self._scale = 100.0 / (math.sqrt(n_w * self._n_seg) * r_off)
        self._z[:] = 0.0
        rec = run.recording
        args = (rec.rows, 0, rec.n, self._tcols, self._sos, self._z)
        # its compiled code called directly (no type resolution per step)
        self._squares = _kernels.entry_point(_dynamic_squares, args)
        self._acc = self._squares(*args)
        self._phi = self._scale * math.sqrt(self._acc)
        self._aligned = run.ctrl_every % run.rec_every == 0
        v = self.variations
        self._encoder = (Encoder(v.encoder_counts, v.encoder_noise, self.step_s,
                                 draw["encoder_seed"])
                         if v is not None and v.encoder_counts and draw["encoder_seed"] >= 0
                         else None)
        self._queue = [self.k_min.copy()] * draw["delay_steps"] or None
        self._draw_info = draw
        return self._observe(), dict(draw)

    def step(self, action):
        run = self._run
        if run is None or run.done:
            raise RuntimeError("step() needs reset() first (the episode is over)")
        k = np.asarray(action, dtype=np.float64)
        if k.shape != self.k_min.shape or not all(map(math.isfinite, k.tolist())):
            raise ValueError(f"action: need {self.k_min.shape[0]} finite k [N m s/rad], "
                             f"not {action!r}")
        if self._queue is not None:
            self._queue.append(k.copy())
            k = self._queue.pop(0)
        rec = run.recording
        n0 = rec.n
        run.step(k, self.action_every)
        self._acc += self._squares(rec.rows, n0, rec.n, self._tcols, self._sos, self._z)
        phi = self._scale * math.sqrt(self._acc)
        obs = self._observe()
        if not run.done:
            reward, self._phi = self._phi - phi, phi
            return obs, reward, False, False, {"running_percent_of_off": phi}
        summary = self.summary()
        m = summary["dynamic_percent_of_off"]
        reward, self._phi = self._phi - m, m
        info = {"running_percent_of_off": phi}
        info.update((key, summary[key]) for key in FINAL_INFO)
        return obs, reward, True, False, info

    # -- what else a caller may read ------------------------------------------
    def _observe(self) -> np.ndarray:
        run = self._run
        row = (run.recording.rows[run.recording.n - 1] if self._aligned
               else run.plant.sample().data)
        if self._encoder is None and self._aligned and self._obs_slice:
            # the recorded row is written once and never again: the kept
            # observation (``sample``) may be a view of it, one copy returned
            self._obs = obs = row[self._obs_slice]
            return obs.copy()
        obs = row[self._obs_slice].copy() if self._obs_slice else row[self._obs_cols]
        if self._encoder is not None:
            obs[self._sp], obs[self._ri] = self._encoder.read(obs[self._sp], obs[self._ri])
        self._obs = obs
        return obs.copy()

    def sample(self):
        """The ``io.channels.Sample`` at this control instant as a batch
        controller gets it (``ClosedLoop.observe``), its speeds those of the
        observation (the encoder's with ``variations``): for running the
        core's laws as policies (``envs.baselines``)."""
        s = self._run.observe()
        s.data[self._sp_cols] = self._obs[self._sp]
        s.data[self._ri_cols] = self._obs[self._ri]
        return s

    def trace(self):
        """The episode's record so far (an ``io.channels.Trace``)."""
        return self._run.trace(self._fc)

    def summary(self) -> dict:
        """``analysis.measures.paper_summary`` of the episode so far against
        this draw's uncontrolled run (at the end: the figures ``compare``
        reports for the same run)."""
        tr = self.trace()
        return paper_summary(paper_parts(tr, WINDOW_S), self._ref, list(tr.segment_names),
                             float(self.rig.rated_torque_nm))
