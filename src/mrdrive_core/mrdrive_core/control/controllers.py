"""The controllers, one implementation for the batch runs and the nodes.

``control_setup(rig)`` prepares, once per rig, what the laws need (FRF
tables, the eq. 10 passive optimum, the eq. 9 law, the estimator config).
``command_k(setup, mode, lines_e, lines_r)`` is the one semi-active/passive
path: the controller node calls it with the lines of an ExcitationSpectrum
message, the batch ``Controller`` with the lines its estimator just
produced, so a lockstep run of the graph and a batch run give bit-identical
commands.

Modes (``MODES`` is defined once, in ``control.registry``): ``"off"``
(k = 0 exactly, the rings decoupled: the paper's uncontrolled rig),
``"passive"`` (the constant eq. 10 optimum), ``"semi-active"`` (eq. 9
solved for every spectrum), ``"feedback"`` (the state feedback of
``control.feedback``: it reads the measured speeds of every state, not
spectra), and ``"plugin"``: a law of the protocol of ``control.plugin``,
named ``package.module:Class`` (``make_controller(rig, "plugin",
law=...)``).  The built-in modes are laws of that protocol too
(``control.builtin``, what the controller node runs); ``Controller`` is
their compiled batch form, bit-identical to them (tests/core/test_plugin.py).

Units: k in N m s/rad, spectra lines (frequency [Hz], amplitude [N m]).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..io.channels import Sample
from ..model.rig import require_rig
from . import estimator as _est
from . import feedback as _fb
from . import frf as _frf
from . import laws as _laws

from .plugin import message_time as _message_time   # a state's time as the nodes see it
from .registry import COMPILED, LAWS, MODES, PLUGIN  # noqa: F401  (MODES re-exported)


@dataclass(frozen=True)
class ControlSetup:
    """Start-up products shared by the controllers of one rig.

    model : FrfModel; table : FrfTable over the device range; passive :
    PassiveResult (eq. 10); law : SemiActiveLaw (eq. 9, fallback = the
    passive optimum); estimator : EstimatorConfig; k_min, k_max : (n_d,)
    device range [N m s/rad]; damper_names : (n_d,) labels.
    """

    model: _frf.FrfModel
    table: _frf.FrfTable
    passive: _laws.PassiveResult
    law: _laws.SemiActiveLaw
    estimator: _est.EstimatorConfig
    k_min: np.ndarray
    k_max: np.ndarray
    damper_names: tuple[str, ...] = ()


def estimator_config(rig) -> _est.EstimatorConfig:
    """The estimator's configuration of a rig: its nameplate and load law
    on the FRF band (no FRF tables needed)."""
    rig = require_rig(rig, "estimator_config")
    return _est.config_from_rig(rig, _frf.rig_frequency_grid(rig))


def control_setup(rig, line=None, cache: bool = True, rig_line=None) -> ControlSetup:
    """Build FRF tables, the passive optimum and the eq. 9 law for a rig
    (its hybrid line unless ``line`` is given).  With ``cache`` and no
    ``line`` the result is kept on disk, keyed by the rig's data and the
    code (``control.cache``; ``MRDRIVE_CACHE=off`` disables it).
    ``rig_line``: the rig's own hybrid line (``model.lines.build_line(rig)``)
    when the caller has built it already: a set-up built on a cache miss
    uses it instead of building it again (the cache stays keyed by the
    rig, so it must be that line; ``line`` is for another one).

    Raises ValueError for a rig without MR dampers (nothing to control).
    """
    rig = require_rig(rig, "control_setup")
    if not rig.dampers:
        raise ValueError(f"rig {rig.name} has no MR dampers: nothing to control "
                         "(an undamped line runs in mode off only)")
    if cache and line is None:
        from .cache import cached_setup
        setup = cached_setup(rig, lambda r: _build_setup(r, rig_line))
    else:
        setup = _build_setup(rig, line)
    _laws.warm_up(setup.law, setup.estimator.freq_hz)   # not in the first control period
    Eq9Step(setup, setup.estimator)(float("nan"), None)  # the batch / feedback path's kernel too
    return setup


def _build_setup(rig, line=None) -> ControlSetup:
    """``control_setup`` computed (no cache)."""
    model = _frf.rig_frf_model(rig, line=line)
    table = _frf.frf_table(model, _frf.rig_axes(rig))
    kmin = np.array([d.k_min for d in rig.dampers], dtype=float)
    kmax = np.array([d.k_max for d in rig.dampers], dtype=float)
    passive = _laws.passive_optimum(model, table, kmin, kmax)
    law = _laws.semi_active_law(table, kmin, kmax, k_fallback=passive.k)
    law.kernel_law   # its low-rank factors computed once, kept with the set-up in the cache
    cfg = _est.config_from_rig(rig, model.freq_hz)
    return ControlSetup(model=model, table=table, passive=passive, law=law,
                        estimator=cfg, k_min=kmin, k_max=kmax,
                        damper_names=tuple(d.name for d in rig.dampers))


def command_k(setup: ControlSetup, mode: str, lines_e=None, lines_r=None):
    """The damping coefficients [N m s/rad] a mode commands.

    off: None (k = 0 exactly); passive: the eq. 10 optimum; semi-active:
    eq. 9 for the excitation lines (n, 2) of (frequency [Hz], amplitude
    [N m]) of the electric and the retarding torque, spread on the FRF grid.
    Always finite and within [k_min, k_max] (the law's fallback otherwise).
    """
    if mode == "off":
        return None
    if mode == "passive":
        return setup.passive.k.copy()
    if mode == "feedback":
        raise ValueError("mode feedback needs the measured speeds of every state: "
                         "use Controller (make_controller), not command_k")
    if mode != "semi-active":
        raise ValueError(f"command_k: mode must be off, passive or semi-active, not {mode!r}")
    cfg = setup.estimator   # compiled spread + eq. 9 (laws.solve_eq9_lines)
    k = _laws.solve_eq9_lines(setup.law, cfg.freq_hz, cfg.line_width_hz, lines_e, lines_r)
    if not np.all(np.isfinite(k)):
        k = setup.law.k_fallback.copy()
    return np.clip(k, setup.k_min, setup.k_max)


class Controller:
    """``callable(Sample) -> k_command`` for ``plant.simulate`` (batch runs).

    Reads ``sample.t``, ``sample.sensor_names`` and ``sample.sensor_speeds``
    only (what the rig's encoders measure), exactly as the estimator and
    controller nodes do: the time goes through its nanosecond stamp, the
    estimator produces the lines an ExcitationSpectrum carries, and
    ``command_k`` turns them into k.  The only mutable part is the
    estimator's filter state and an optional log of (t [s], k [N m s/rad],
    slip [-]) for Fig. 6-like plots.  Mode feedback reads
    ``sample.ring_speeds`` too and runs ``feedback.FeedbackLaw`` of
    ``design`` (a FeedbackDesign; its law "spectral" also needs the
    ControlSetup: the eq. 9 command of this state is its base).

    ``command_every`` N (mode semi-active): the estimator sees every sample,
    a new k is computed for every N-th call only (calls 0, N, 2N, ...) and
    held in between, as the graph does with the plant's ``command_every``
    and the estimator's ``decimation`` set to N.  Mode feedback answers
    every state (N must be 1).
    """

    def __init__(self, setup: ControlSetup | None, mode: str, log: bool = True,
                 design: "_fb.FeedbackDesign | None" = None, command_every: int = 1):
        if mode not in COMPILED:
            raise ValueError(f"mode must be one of {COMPILED}, not {mode!r} (the other "
                             "modes: make_controller)")
        if int(command_every) < 1:
            raise ValueError(f"command_every must be >= 1, not {command_every!r}")
        if mode == "feedback" and int(command_every) != 1:
            raise ValueError("mode feedback answers every state: command_every must be 1")
        self.command_every = int(command_every)
        #: mode off: every command None (k = 0 exactly), so a batch run may
        #: integrate it as the uncontrolled run (``plant.simulate(controller=None)``)
        self.uncontrolled = mode == "off"
        self._calls = 0
        self._k_held = None
        if mode == "feedback" and design is None:
            raise ValueError("mode feedback needs a FeedbackDesign")
        self.law = _fb.FeedbackLaw(design) if mode == "feedback" else None
        if setup is None and mode != "off" and (self.law is None or self.law.needs_eq9):
            raise ValueError(f"mode {mode!r} needs a ControlSetup")
        self.setup = setup
        self.mode = mode
        self.cfg = setup.estimator if setup is not None else None
        self._step = None
        self._names = None
        self._schema = self._speeds_cols = None   # of the last Sample (fast path)
        self.log = [] if log else None

    @property
    def state(self) -> _est.EstimatorState:
        """The estimator's filter state after the last sample."""
        if self._step is None:
            return _est.EstimatorState()
        st = self._step.state
        return _est.EstimatorState(t=float(st[0]), speeds=st[1:3].copy())

    def __call__(self, sample):
        if self.mode == "off":
            return None
        if self.mode == "passive":
            return self.setup.passive.k.copy()
        if self.law is not None:
            return self._feedback(sample)
        k, slip = self._eq9(sample)
        if self.log is not None and (self._calls - 1) % self.command_every == 0:
            self.log.append((float(self._step.state[0]), k.copy(), slip))  # new commands only
        return k

    def _eq9(self, sample):
        """(eq. 9 command, slip) of this sample (the estimator steps; a new
        command every ``command_every``-th call, the last one held between)."""
        schema = getattr(sample, "schema", None)
        if schema is not None and schema is self._schema:   # a Sample, as the last one
            t, speeds = sample.data[0], sample.data[self._speeds_cols]
        else:
            names = tuple(getattr(sample, "sensor_names", ()))
            if names != self._names:  # rows of "motor" and "tool" in this stream
                self.cfg = _est.with_sensor_rows(self.cfg, names)
                self._names = names
                state = None if self._step is None else self._step.state
                self._step = Eq9Step(self.setup, self.cfg, state)
            t, speeds = getattr(sample, "t", float("nan")), getattr(sample, "sensor_speeds", None)
            if isinstance(sample, Sample):
                self._schema, self._speeds_cols = schema, schema.columns("sensor_speeds")
        t = _message_time(t)
        self._calls += 1
        solve = not (self._calls - 1) % self.command_every
        slip = self._step(t, speeds, solve)
        if solve:
            self._k_held = self._step.k.copy()
        return self._k_held.copy(), slip

    def _feedback(self, sample):
        k9 = self._eq9(sample)[0] if self.law.needs_eq9 else None
        k = self.law(sample.sensor_names, sample.sensor_speeds, sample.ring_speeds, k9)
        if self.log is not None:
            self.log.append((_message_time(sample.t), k.copy(), float("nan")))
        return k


class Eq9Step:
    """``estimator.update`` followed by ``command_k(setup, "semi-active",
    ...)`` of its lines, compiled into one call (``_eq9_kernel.
    semi_active_step``): the same operations, so the same k to the last bit
    as the estimator and controller nodes' path (tested), without its
    per-step Python objects.  ``state`` = [t [s], motor, tool speed
    [rad/s]] (the EstimatorState, mutable); ``k`` [N m s/rad] the last
    command."""

    def __init__(self, setup: ControlSetup, cfg: _est.EstimatorConfig, state=None):
        from . import _eq9_kernel as _kern

        sync, sn, sb, fmax = _est._constants(cfg)
        self.c = np.array([sync, sn, sb, fmax, cfg.supply_hz, cfg.a_fs, cfg.rated_torque_nm,
                           cfg.a_slip, cfg.breakdown_ratio, cfg.rated_speed_rad_s,
                           cfg.load_z, cfg.load_k, cfg.tau_s, 2 * cfg.sync_speed_rad_s])
        self.state = (np.array([np.nan, 0.0, 0.0]) if state is None
                      else np.array(state, dtype=float))
        self.rows = (int(cfg.motor_index), int(cfg.tool_index))
        law = setup.law
        freq = np.ascontiguousarray(cfg.freq_hz, dtype=float)
        n_rows = law.kernel_args[0].shape[0]
        if n_rows != 2 * freq.shape[0]:   # one grid by construction (control_setup)
            raise ValueError(f"the eq. 9 table has {n_rows} rows, the estimator's grid "
                             f"{freq.shape[0]} frequencies: not one control set-up")
        self.k = np.empty(len(law.axes))
        est = _kern.EstimatorArrays(constants=self.c, freq=freq,
                                    width=float(cfg.line_width_hz),
                                    lines_e=np.empty((2, 2)),
                                    lines_r=np.empty((_kern.MAX_LINES_R, 2)))
        self._args = (est, law.kernel_law, law.kernel_work(2 + _kern.MAX_LINES_R),
                      np.asarray(setup.k_min, float), np.asarray(setup.k_max, float), self.k)
        self._kernel = _kern.semi_active_step

    def __call__(self, t: float, sensor_speeds, solve: bool = True) -> float:
        """Step with a measurement (t [s], sensor speeds [rad/s]); returns
        the slip [-]; with ``solve`` the command is in ``self.k``."""
        v = sensor_speeds
        if not (isinstance(v, np.ndarray) and v.dtype == np.float64 and v.ndim == 1):
            try:
                v = np.asarray(v, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                v = np.empty(0)
        est, law, work, lo, hi, k = self._args
        return self._kernel(est, self.state, float(t), v, self.rows[0], self.rows[1],
                            bool(solve), law, work, lo, hi, k)


def make_controller(rig, mode: str, line=None, setup: ControlSetup | None = None,
                    design: "_fb.FeedbackDesign | None" = None, command_every: int = 1,
                    law: str | None = None, law_params=None, budget_s: float | None = None,
                    max_failures: int | None = None, log=None):
    """``callable(Sample) -> k_command`` for ``plant.simulate``.

    Parameters
    ----------
    rig : Rig.
    mode : one of ``registry.MODES``: "off" | "passive" | "semi-active" |
        "feedback" (``registry.COMPILED``: the compiled ``Controller``) |
        "receding" (its class through a trusted ``plugin.LawController``, as
        the controller node runs it) | "plugin".
    line : LinearLine used for the controller's FRFs (default: the rig's
        hybrid line) or the feedback observer's (default: its modal line).
    setup : a prebuilt ControlSetup (skips the start-up computation).
    design : a prebuilt FeedbackDesign (mode feedback; default
        ``feedback.rig_design(rig)``).
    command_every : modes semi-active and spectra plug-ins: a new k every
        N-th call only, held in between (see ``Controller``).
    law, law_params : mode plugin: ``package.module:Class`` and its own
        parameters (a mapping or a JSON/YAML text); ``plugin.start_law``.
        ``law_params`` also of a built-in law without a compiled form
        (mode receding: ``optimal.receding_mode.Receding``'s parameters).
    budget_s, max_failures, log : mode plugin: the guard's wall-clock budget
        per call [s] (None: not checked, the batch default), failures in a
        row before the passive optimum, and its log sink
        (``plugin.LawRunner``).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, not {mode!r}")
    if mode == PLUGIN:
        return plugin_controller(rig, law, law_params, setup=setup or control_setup(rig, line=line),
                                 command_every=command_every, budget_s=budget_s,
                                 max_failures=max_failures, log=log)
    if mode not in COMPILED:     # a registered law without a compiled form: its own class
        return plugin_controller(rig, None, law_params,
                                 setup=setup or control_setup(rig, line=line), mode=mode)
    if mode == "off":
        return Controller(None, "off")
    if mode == "feedback":
        design = design or _fb.rig_design(rig, line=line)
        if design.gains.law == "spectral":
            setup = setup or control_setup(rig, line=line)
        return Controller(setup, mode, design=design, command_every=command_every)
    return Controller(setup or control_setup(rig, line=line), mode,
                      command_every=command_every)


def law_context(rig, setup: ControlSetup, control_period_s: float = 1e-3):
    """The ``plugin.LawContext`` of a rig and its ControlSetup."""
    from .plugin import LawContext

    return LawContext(rig=rig, k_min=setup.k_min.copy(), k_max=setup.k_max.copy(),
                      damper_names=tuple(setup.damper_names),
                      control_period_s=float(control_period_s), setup=setup)


def plugin_controller(rig, law: str | None, law_params=None, *, setup: ControlSetup,
                      command_every: int = 1, budget_s: float | None = None,
                      max_failures: int | None = None, log=None, control_period_s=1e-3,
                      mode: str = PLUGIN):
    """Mode plugin in the batch core: the law ``package.module:Class`` loaded
    and started as the controller node does (``plugin.start_law``), behind
    its ``LawRunner``, as a ``plugin.LawController``.  ``mode`` a built-in
    law's (``registry.LAWS``, ``law`` None): its class, trusted as the node
    trusts it (no budget, no clip)."""
    from . import plugin as _pl
    from .registry import law_spec

    spec = law_spec(mode, law)
    started = _pl.start_law(spec, law_context(rig, setup, control_period_s), law_params)
    runner = _pl.LawRunner(started, law_context(rig, setup, control_period_s),
                           budget_s=budget_s, log=log, name=f"law {spec}",
                           max_failures=max_failures or _pl.DEFAULT_MAX_FAILURES,
                           trusted=mode in LAWS)
    return _pl.LawController(runner, estimator=setup.estimator, command_every=command_every)
