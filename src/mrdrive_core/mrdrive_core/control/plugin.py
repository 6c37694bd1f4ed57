"""Control laws as plug-ins: the protocol, its loader, and the guard.

A **law** is a class named ``package.module:Class`` (importable on
``sys.path``).  The same three calls run it in the controller node
(``-p mode:=plugin -p law:=package.module:Class``) and in the batch core
(``mrdrive compare --law package.module:Class``), so a lockstep graph run
equals the batch run bit for bit:

1. ``Class(**params)``: the law's own parameters (the node's ``law_params``,
   compare's ``--law-params``: one JSON/YAML mapping).
2. ``law.start(context)`` once, before the first state: a ``LawContext``
   (the rig, the device range ``k_min``/``k_max`` [N m s/rad], the damper
   names, the control period [s], the control set-up of the built-in laws).
3. ``law.command(x)`` per state, returning one k per damper [N m s/rad] in
   the dampers' order.  ``x`` depends on the class attribute ``wants``:

   * ``"state"`` (default): a ``Measured`` of what the rig measures, i.e. the
     measured part of a ``Sample``: ``t`` [s], ``sensor_names``,
     ``sensor_speeds`` [rad/s], ``ring_speeds`` [rad/s], ``sensor_angles``
     [rad] (empty or NaN where not measured; a law must read no other
     attribute; a ``io.channels.Sample`` has the same five);
   * ``"spectra"``: a ``Lines`` of the estimator's excitation lines (what an
     ExcitationSpectrum carries): ``t`` [s], ``lines_e``, ``lines_r`` (n, 2)
     of (frequency [Hz], amplitude [N m]), ``slip`` [-].

Optional: ``reset()`` (a new run: the state time jumped back; not called on
a law that has answered nothing since its start or its last reset),
``warm_up()`` (the controller node calls it once after ``start``, before the
first state, so that a process's first-time costs are not paid on the rig's
first state; it must leave the law as started), ``close()``
(the run is over), ``needs_sensors`` (the cross-sections whose finite speeds
the law reads; default ``("motor", "tool")`` for spectra laws, none for
state laws) and ``needs_ring_speeds`` (bool, default False): the controller
checks them against its first drive_state.  Two more for a state law in a
realtime graph (the controller node reads them after ``start``):
``planned_delay_s`` [s] (default 0), the delay after the answered state
that the law plans its k for (it plans for its own latency): the
controller puts it in each DamperCommand and the device widens that
command's age limit by it (docs/topic-contract.md); and ``answers_newest``
(bool, default False): the law takes the time between two states from their
``t`` (it tolerates states left out), so the controller may answer only
the newest of the states that queued up while it computed, and drop the
rest (counted on /diagnostics).  A device with ``timed_commands`` (the
default) holds a command that arrives before its planned time until then
(``control.timing``); the batch core's ``LawController`` applies that rule
too (``timed``), so a lockstep graph equals the batch run; it has no
backlog, so ``answers_newest`` does nothing there.  ``decision_cost()``
(optional, any law): a JSON-able dict of what the run's decisions cost, put
in the controller's statistics line at stop under ``decision_cost`` (mode
receding: ``receding.decision_cost``, the decisions' CPU on their thread
and wall time, p50 / p99 / max [s]).

**Failures.**  ``LawRunner`` calls the law and checks what comes back.  A
call that raises, returns something that is not numbers, the wrong number of
values or a non-finite value, or (with a ``budget_s``) takes longer than the
budget is a *failure*: counted by cause, logged once per cause with the
reason, and the last valid command is returned instead (the passive eq. 10
optimum before the first one); after ``max_failures`` failures in a row the
passive optimum is returned until the law answers validly again.  A valid
answer is clipped to [k_min, k_max].  The built-in laws are trusted (no
budget, no clip: they already guarantee their range).
"""
from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

from ..io.channels import stamp_ns, stamp_time
from .feedback import Measured

__all__ = ["Law", "LawContext", "Lines", "Measured", "LawRunner", "LawController",
           "load_law_class", "parse_law_params", "start_law", "message_lines",
           "DEFAULT_MAX_FAILURES", "CAUSES"]

def message_time(t) -> float:
    """The time [s] a node computes from the state's stamp (its integer
    nanoseconds); non-finite or non-numeric times pass unchanged (the
    estimator ignores them)."""
    try:
        t = float(t)
    except (TypeError, ValueError):
        return float("nan")
    return stamp_time(stamp_ns(t)) if np.isfinite(t) else t


#: failures in a row after which the runner commands the passive optimum
DEFAULT_MAX_FAILURES = 10

#: the cross-sections the estimator reads: what a spectra law needs by default
ESTIMATOR_SENSORS = ("motor", "tool")

#: the failure causes a ``LawRunner`` counts
CAUSES = ("raised", "not numbers", "wrong length", "non-finite", "overran")


@dataclass(frozen=True)
class LawContext:
    """What a law is given at start.

    rig : the Rig (``model.rig.Rig``); k_min, k_max : (n_d,) device range
    [N m s/rad]; damper_names : (n_d,) in the order of k; control_period_s :
    the period of the states [s]; setup : the ``controllers.ControlSetup``
    of the rig (FRF tables, eq. 10 optimum, eq. 9 law; None without one).
    """

    rig: Any
    k_min: np.ndarray
    k_max: np.ndarray
    damper_names: tuple
    control_period_s: float = 1e-3
    setup: Any = field(default=None, repr=False)


@dataclass(frozen=True)
class Lines:
    """The excitation a spectra law is given: t [s] (the state's stamp);
    lines_e, lines_r : (n, 2) of (frequency [Hz], amplitude [N m]) of the
    electric and the retarding torque, as the controller reads them from an
    ExcitationSpectrum (``message_lines``); slip [-]."""

    t: float
    lines_e: np.ndarray
    lines_r: np.ndarray
    slip: float = float("nan")


@runtime_checkable
class Law(Protocol):
    """The protocol of a control law (module doc)."""

    wants: str

    def start(self, context: LawContext) -> None: ...

    def command(self, x) -> Sequence[float]: ...


def clean_lines(frequencies, electric, retarding):
    """(lines_e, lines_r) (n, 2) from an ExcitationSpectrum's three arrays
    (frequency [Hz], electric / retarding amplitude [N m]); None when their
    lengths differ.  Non-finite frequencies are dropped, non-finite
    amplitudes count as 0, amplitudes as magnitudes."""
    f = np.asarray(frequencies, dtype=float)
    ae = np.asarray(electric, dtype=float)
    ar = np.asarray(retarding, dtype=float)
    if not (len(f) == len(ae) == len(ar)):
        return None
    ok = np.isfinite(f)
    f, ae, ar = f[ok], ae[ok], ar[ok]
    ae = np.where(np.isfinite(ae), np.abs(ae), 0.0)
    ar = np.where(np.isfinite(ar), np.abs(ar), 0.0)
    return np.column_stack([f, ae]), np.column_stack([f, ar])


def message_lines(spec):
    """The (lines_e, lines_r) a controller reads from the ExcitationSpectrum
    of an ``estimator.Spectra`` (electric lines first with retarding
    amplitude 0, then the retarding ones): the batch core's spectra path."""
    le, lr = np.asarray(spec.lines_e, float), np.asarray(spec.lines_r, float)
    return clean_lines(np.concatenate([le[:, 0], lr[:, 0]]),
                       np.concatenate([le[:, 1], np.zeros(len(lr))]),
                       np.concatenate([np.zeros(len(le)), lr[:, 1]]))


def load_law_class(spec: str):
    """The class named ``spec`` = ``package.module:Class``.

    Raises ValueError naming the field ``law`` and the reason."""
    if not isinstance(spec, str) or spec.count(":") != 1:
        raise ValueError(f"law: {spec!r} is not package.module:Class")
    module, name = spec.split(":")
    if not module or not name.isidentifier():
        raise ValueError(f"law: {spec!r} is not package.module:Class")
    try:
        mod = importlib.import_module(module)
    except Exception as exc:    # ImportError or an error inside the module
        raise ValueError(f"law: cannot import {module!r} ({type(exc).__name__}: {exc})") \
            from None
    cls = getattr(mod, name, None)
    if cls is None:
        raise ValueError(f"law: module {module!r} has no {name!r}")
    if not callable(cls):
        raise ValueError(f"law: {spec} is not a class")
    return cls


def parse_law_params(text) -> dict:
    """The law's own parameters from a JSON (or YAML) mapping; "" -> {}.

    Raises ValueError naming the field ``law_params`` and the reason."""
    if isinstance(text, Mapping):
        return dict(text)
    if text is None or not str(text).strip():
        return {}
    import yaml

    try:
        value = yaml.safe_load(str(text))
    except yaml.YAMLError as exc:
        raise ValueError(f"law_params: not JSON/YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise ValueError(f"law_params: must be a mapping of names to values, not {text!r}")
    return value


def start_law(spec: str, context: LawContext, params=None):
    """Load, construct (``Class(**params)``) and start a law; returns it.

    Raises ValueError naming the field (``law``, ``law_params``) and the reason."""
    cls = load_law_class(spec)
    params = parse_law_params(params)
    try:
        law = cls(**params)
    except TypeError as exc:
        raise ValueError(f"law_params: {spec} does not take {sorted(params)} ({exc})") from None
    wants = getattr(law, "wants", "state")
    if wants not in ("state", "spectra"):
        raise ValueError(f"law: {spec}.wants must be 'state' or 'spectra', not {wants!r}")
    if not callable(getattr(law, "command", None)):
        raise ValueError(f"law: {spec} has no command(x) method")
    start = getattr(law, "start", None)
    if callable(start):
        start(context)
    return law


def wants(law) -> str:
    """"state" or "spectra": what ``law.command`` is given."""
    return getattr(law, "wants", "state")


def needs(law) -> tuple[tuple[str, ...], bool]:
    """(sensor names whose finite speeds the law reads, needs every ring speed)."""
    default = ESTIMATOR_SENSORS if wants(law) == "spectra" else ()
    return (tuple(getattr(law, "needs_sensors", default)),
            bool(getattr(law, "needs_ring_speeds", False)))


class LawRunner:
    """``runner(x) -> k`` (n_d,) [N m s/rad]: a law called through the guard
    of the module doc; never returns an invalid command.

    law : a started law; context : its LawContext (range, passive optimum);
    budget_s : wall-clock budget per call [s] (None or 0: not checked; the
    controller node's ``law_budget_s``); max_failures : failures in a row
    before the passive optimum; log : ``log(text)`` for the one line per
    cause (and the fall-back and recovery); clock : ``() -> s`` (tests);
    trusted : a built-in law (no budget, no clip, None passes: mode off).

    counts : {cause: failures}; failures : their total; in_row : the
    current run of failures; fallbacks : how often the passive optimum
    took over.
    """

    def __init__(self, law, context: LawContext, *, budget_s: float | None = None,
                 max_failures: int = DEFAULT_MAX_FAILURES,
                 log: Callable[[str], None] | None = None,
                 clock: Callable[[], float] = time.perf_counter, trusted: bool = False,
                 name: str = "law"):
        if int(max_failures) < 1:
            raise ValueError(f"law_max_failures must be >= 1, not {max_failures!r}")
        self.law = law
        self.name = name
        self.trusted = trusted
        self.budget_s = None if trusted or not budget_s else float(budget_s)
        self.max_failures = int(max_failures)
        self.log = log or (lambda text: None)
        self.clock = clock
        self.k_min = np.asarray(context.k_min, dtype=float)
        self.k_max = np.asarray(context.k_max, dtype=float)
        setup = context.setup
        self.k_passive = (np.asarray(setup.passive.k, dtype=float).copy() if setup is not None
                          else self.k_min.copy())
        self.k_last = self.k_passive.copy()
        self.counts = {c: 0 for c in CAUSES}
        self.failures = 0
        self.in_row = 0
        self.fallbacks = 0
        self._logged: set[str] = set()
        self.fresh = True       # not called since the law's start or its last reset
        self.resets = 0         # resets passed on to the law

    @property
    def wants(self) -> str:
        return wants(self.law)

    def __call__(self, x):
        self.fresh = False
        t0 = self.clock() if self.budget_s is not None else 0.0
        try:
            k = self.law.command(x)
        except Exception as exc:   # a law that fails does not take the rig with it
            return self._failed("raised", f"raised {type(exc).__name__}: {exc}")
        if self.budget_s is not None:
            dt = self.clock() - t0
            if dt > self.budget_s:
                return self._failed("overran", f"took {dt * 1e3:.3g} ms, more than the "
                                    f"budget of {self.budget_s * 1e3:.3g} ms")
        if k is None and self.trusted:
            return None                      # mode off: k = 0 exactly
        try:
            k = np.array(k, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            return self._failed("not numbers", f"returned {_short(k)} ({exc})")
        if k.shape[0] != self.k_min.shape[0]:
            return self._failed("wrong length", f"returned {k.shape[0]} values for "
                                f"{self.k_min.shape[0]} dampers")
        if not np.all(np.isfinite(k)):
            return self._failed("non-finite", f"returned non-finite k {k.tolist()}")
        if not self.trusted:
            k = np.clip(k, self.k_min, self.k_max)
        if self.in_row >= self.max_failures:
            self.log(f"{self.name}: answering again after {self.in_row} failures in a row: "
                     "its commands are applied again")
        self.in_row = 0
        self.k_last = k
        return k.copy()

    def _failed(self, cause: str, reason: str) -> np.ndarray:
        self.counts[cause] += 1
        self.failures += 1
        self.in_row += 1
        if cause not in self._logged:
            self._logged.add(cause)
            self.log(f"{self.name} failed: {reason}; keeping the last valid command "
                     f"(passive after {self.max_failures} failures in a row; further "
                     f"'{cause}' failures are counted, not logged)")
        if self.in_row == self.max_failures:
            self.fallbacks += 1
            self.log(f"{self.name}: {self.in_row} failures in a row: commanding the passive "
                     f"eq. 10 optimum {self.k_passive.tolist()} N*m*s/rad")
        k = self.k_passive if self.in_row >= self.max_failures else self.k_last
        return k.copy()

    def reset(self) -> None:
        """A new run: the law's ``reset`` (when it has one), unless the law has
        answered nothing since its ``start`` or its last reset (it is as new:
        mode receding's law rebuilds its horizon model in a reset, which the
        controller's start-up paid twice)."""
        if self.fresh:
            return
        reset = getattr(self.law, "reset", None)
        if callable(reset):
            reset()
            self.resets += 1
        self.fresh = True

    def close(self) -> None:
        """The run is over: the law's ``close`` (when it has one)."""
        close = getattr(self.law, "close", None)
        if callable(close):
            close()


def _short(value, n: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= n else text[:n - 3] + "..."


class LawController:
    """``callable(Sample) -> k`` for ``plant.simulate``: a law through its
    ``LawRunner``, given exactly what the controller node gives it.

    A state law gets a ``Measured`` of each sample (time through its
    nanosecond stamp, the sensor and ring speeds); a spectra law the
    ``Lines`` that the estimator node's ExcitationSpectrum of this sample
    carries (the same estimator step, ``message_lines``).  ``command_every``
    N: the law answers every N-th sample (calls 0, N, 2N, ...), its
    command held in between, as the graph with the plant's
    ``command_every`` and the estimator's ``decimation`` N.  ``log``: the
    new commands as (t [s], k [N m s/rad], nan) (Controller's log).
    ``timed``: a command whose law declares a ``planned_delay_s`` acts from
    the sample at its state's time plus that delay (at most
    ``max_planned_delay_s`` [s]), k_min before the first acts, as the
    device with ``timed_commands`` applies it (``control.timing``); False:
    every command acts at once (a study that puts its own transport delay
    behind the law: ``timing.TimedDevice``).
    """

    def __init__(self, runner: LawRunner, estimator=None, command_every: int = 1,
                 log: bool = True, timed: bool = True,
                 max_planned_delay_s: float | None = None):
        if int(command_every) < 1:
            raise ValueError(f"command_every must be >= 1, not {command_every!r}")
        if runner.wants == "spectra" and estimator is None:
            raise ValueError("a spectra law needs the estimator's configuration")
        if runner.wants == "state" and int(command_every) != 1:
            raise ValueError("a state law answers every state: command_every must be 1")
        self.runner = runner
        self.law = runner.law
        self.cfg = estimator
        self.command_every = int(command_every)
        self._calls = 0
        self._k = None
        self._names = None
        self._state = None
        self.log = [] if log else None
        self.timed = bool(timed)
        self.max_planned_delay_s = max_planned_delay_s
        self._device = None

    def __call__(self, sample):
        t = message_time(getattr(sample, "t", float("nan")))
        names = tuple(getattr(sample, "sensor_names", ()))
        speeds = np.asarray(getattr(sample, "sensor_speeds", ()), dtype=float)
        new = not self._calls % self.command_every
        self._calls += 1
        if self.runner.wants == "spectra":
            x = self._lines(t, names, speeds)
        else:
            x = Measured(t, names, speeds,
                         np.asarray(getattr(sample, "ring_speeds", ()), dtype=float),
                         np.asarray(getattr(sample, "sensor_angles", ()), dtype=float))
        if new:
            self._k = self.runner(x)
            if self.log is not None:
                self.log.append((t, None if self._k is None else self._k.copy(),
                                 float("nan")))
        if self.timed:
            return self._timed(t, float(getattr(sample, "t", t)))
        return None if self._k is None else self._k.copy()

    def _timed(self, state_t: float, now_t: float):
        """The command in effect under the device's timed rule."""
        from . import timing

        if self._device is None:
            cap = (timing.MAX_PLANNED_DELAY_S if self.max_planned_delay_s is None
                   else self.max_planned_delay_s)
            self._device = timing.TimedApply(self.runner.k_min, cap)
        self._device.offer(state_t, self._k, timing.planned_delay(self.law), now_t)
        return self._device.in_effect(now_t)

    def _lines(self, t, names, speeds):
        from . import estimator as _est

        if names != self._names:
            self.cfg = _est.with_sensor_rows(self.cfg, names)
            self._names = names
        if self._state is None:
            self._state = _est.EstimatorState()
        self._state, spec = _est.update(self.cfg, self._state, t, list(speeds))
        le, lr = message_lines(spec)
        return Lines(t=t, lines_e=le, lines_r=lr, slip=float(spec.slip))
