"""The one output schema: the channels of a drive state, and their containers.

A state of the drive (what the simulated plant computes and what the real
rig's driver measures) is a row of named channels.  ``CHANNELS`` is the only
place where the channels are listed: the plant's compiled record, the result
containers (``Trace``, ``Sample``), the DriveState packing of the nodes
(``mrdrive_common.messages``), the MCAP reader (``runlog``) and the report
all derive their layout from it.  Adding a channel means adding one entry
here (and, if it is carried by ``DriveState``, the message field of the same
name).

Each channel has a *group* that fixes its width from the line:

    "time"      1 column                         (t)
    "scalar"    1 column                         (e.g. the motor torque)
    "sensors"   one column per measured cross-section (``sensor_names``)
    "dampers"   one column per MR damper          (``damper_names``)
    "segments"  one column per named segment      (``segment_names``)
    "currents"  the stator currents alpha, beta   (2 columns)

An *optional* channel (``Channel.optional``) has its columns only in a
schema that carries it (``Schema.optional``, e.g. the coil currents of
current-driven dampers, the encoder angles of real sensing); elsewhere its
width is 0, so the rows of a plant without it are laid out as before.

A channel a source does not measure (real sensing, ``model.sensing``; the
``udp`` backend) is NaN in its rows and travels as an empty array in the
message (a NaN for the scalar fields); ``absent(trace, name)`` says so.

Time stamps: a state's time travels as an integer number of nanoseconds
(``stamp_ns``); every consumer converts it back with ``stamp_time``, so a
batch run and the node graph see bit-identical times.

Units: SI (s, rad/s, N m, N m s/rad, A).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

import numpy as np


@dataclass(frozen=True)
class Channel:
    """One output channel.

    name : field name in ``Trace``/``Sample`` and in ``DriveState``.
    group : see the module docstring (fixes the width).
    unit : SI unit.
    description : what it is (paper equation where one applies).
    in_message : carried by ``mrdrive_msgs/DriveState`` (else recording-side only).
    optional : columns only in a schema that names it in ``Schema.optional``.
    """

    name: str
    group: str
    unit: str
    description: str
    in_message: bool = True
    optional: bool = False


#: every channel of a state, in row order (the single definition)
CHANNELS: tuple[Channel, ...] = (
    Channel("t", "time", "s", "time of the state"),
    Channel("sensor_speeds", "sensors", "rad/s",
            "absolute angular speed of each measured cross-section"),
    Channel("ring_speeds", "dampers", "rad/s",
            "absolute angular speed of each damper's free ring (eq. 7)"),
    Channel("segment_torques", "segments", "N m",
            "elastic torque G J_E dtheta/dx transmitted by each named segment"),
    Channel("motor_torque", "scalar", "N m", "motor electromagnetic torque T_e (eq. 11)"),
    Channel("motor_currents", "currents", "A", "stator currents i_alpha, i_beta"),
    Channel("retarding_torque", "scalar", "N m", "tool retarding torque M_r (eq. 12)"),
    Channel("damper_torques", "dampers", "N m", "torque of each damper on the shaft (eq. 6)"),
    Channel("k_effective", "dampers", "N m s/rad",
            "damping coefficient in effect (after the actuator lag)"),
    Channel("k_command", "dampers", "N m s/rad",
            "damping coefficient commanded (held since the last command)",
            in_message=False),
    # optional: DriveState's coil_currents and sensor_angles (empty when not carried;
    # a recording older than the fields reads without them, io.runlog)
    Channel("coil_currents", "dampers", "A",
            "coil current of each damper (current-driven dampers only)", optional=True),
    Channel("sensor_angles", "sensors", "rad",
            "encoder angle of each measured cross-section, unwrapped from the "
            "standstill at t = 0 (real sensing; the tool's with an index pulse: from "
            "the index mark, NaN before it, ideal sensing too)", optional=True),
)

#: the optional channels (``Schema.optional``)
OPTIONAL = tuple(c.name for c in CHANNELS if c.optional)

#: index of each channel in CHANNELS (the kernels address columns by it)
INDEX = {c.name: i for i, c in enumerate(CHANNELS)}

#: the names array of the message that labels each group's columns
GROUP_NAMES_FIELD = {"sensors": "sensor_names", "dampers": "damper_names",
                     "segments": "segment_names"}

#: the two labels of the "currents" group
CURRENT_NAMES = ("alpha", "beta")


def stamp_ns(t: float) -> int:
    """A time [s] as the integer nanoseconds a message header carries."""
    return int(round(float(t) * 1e9))


def stamp_time(ns: int) -> float:
    """The time [s] every consumer uses for a stamp of ``ns`` nanoseconds
    (seconds and nanoseconds added exactly as a ROS header's are)."""
    ns = int(ns)
    return float(ns // 1_000_000_000) + 1e-9 * float(ns % 1_000_000_000)


@dataclass(frozen=True)
class Schema:
    """The channel layout of one line: column ranges and labels.

    sensor_names, damper_names, segment_names : labels of the groups' columns.
    optional : the optional channels this schema carries (``OPTIONAL``);
        the others have no columns.
    """

    sensor_names: tuple[str, ...]
    damper_names: tuple[str, ...]
    segment_names: tuple[str, ...]
    optional: tuple[str, ...] = ()
    _start: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "sensor_names", tuple(self.sensor_names))
        object.__setattr__(self, "damper_names", tuple(self.damper_names))
        object.__setattr__(self, "segment_names", tuple(self.segment_names))
        bad = [n for n in self.optional if n not in OPTIONAL]
        if bad:
            raise ValueError(f"not optional channels: {bad} (optional: {OPTIONAL})")
        object.__setattr__(self, "optional", tuple(n for n in OPTIONAL if n in self.optional))
        start, c = [], 0
        for ch in CHANNELS:
            start.append(c)
            c += self.width(ch.name)
        object.__setattr__(self, "_start", tuple(start) + (c,))

    @classmethod
    def of_line(cls, line, damper_names: Iterable[str] | None = None) -> "Schema":
        """The schema of a ``LinearLine`` (its sensor, damper and segment names)."""
        names = line.damper_names if damper_names is None else damper_names
        return cls(tuple(line.sensor_names), tuple(names), tuple(line.segment_names))

    def labels(self, group: str) -> tuple[str, ...]:
        """Column labels of a group."""
        if group in ("time", "scalar"):
            return ("",)
        if group == "currents":
            return CURRENT_NAMES
        return getattr(self, GROUP_NAMES_FIELD[group])

    def width(self, name: str) -> int:
        """Number of columns of channel ``name`` (0: an optional channel
        this schema does not carry)."""
        ch = CHANNELS[INDEX[name]]
        if ch.optional and name not in self.optional:
            return 0
        return len(self.labels(ch.group))

    def with_optional(self, *names: str) -> "Schema":
        """The same labels, carrying the optional channels ``names`` too."""
        return Schema(self.sensor_names, self.damper_names, self.segment_names,
                      tuple(self.optional) + tuple(names))

    def columns(self, name: str) -> slice:
        """Column range of channel ``name`` in a row."""
        i = INDEX[name]
        return slice(self._start[i], self._start[i + 1])

    @property
    def n_columns(self) -> int:
        """Width of a row."""
        return self._start[-1]

    def starts(self) -> np.ndarray:
        """(len(CHANNELS) + 1,) int64 first column of each channel (and the
        row width), in CHANNELS order: what the compiled record uses."""
        return np.asarray(self._start, dtype=np.int64)

    def is_scalar(self, name: str) -> bool:
        """True for the one-column channels ("time", "scalar" groups)."""
        return CHANNELS[INDEX[name]].group in ("time", "scalar")

    def units(self) -> dict[str, str]:
        """{channel: SI unit}."""
        return {c.name: c.unit for c in CHANNELS}


class _Channels:
    """Attribute access to the channels of ``self.data`` (rows in the last axis)."""

    __slots__ = ()

    def __getattr__(self, name):
        if name in INDEX:
            x = self.data[..., self.schema.columns(name)]
            return x[..., 0] if self.schema.is_scalar(name) else x
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")

    @property
    def sensor_names(self) -> tuple[str, ...]:
        return self.schema.sensor_names

    @property
    def damper_names(self) -> tuple[str, ...]:
        return self.schema.damper_names

    @property
    def segment_names(self) -> tuple[str, ...]:
        return self.schema.segment_names

    def channel(self, name: str) -> np.ndarray:
        """The values of channel ``name`` (same as the attribute)."""
        return getattr(self, name)


class Sample(_Channels):
    """One state: a row of the schema.  ``sample.t`` [s] is a float, the
    group channels (``sensor_speeds``, ...) are 1-D views into the row."""

    __slots__ = ("schema", "data")

    def __init__(self, schema: Schema, row: np.ndarray):
        self.schema = schema
        self.data = np.asarray(row, dtype=float).reshape(schema.n_columns)

    @property
    def t(self) -> float:
        return float(self.data[0])

    def copy(self) -> "Sample":
        return Sample(self.schema, self.data.copy())

    def __repr__(self) -> str:
        return f"Sample(t={self.t:.6g} s, {self.schema.n_columns} columns)"


class Trace(_Channels):
    """Time histories of the channels: rows = states at ``t`` [s].

    data : (n_samples, schema.n_columns); channel attributes are (n,) for
    the one-column channels and (n, width) for the groups.
    settings : how the trace was made (model, step, rates, source, ...); the
    analysis reads ``settings["quasi_static_cutoff_hz"]`` when present.
    energy : the plant's energy bookkeeping at the end [J] (simulations).
    """

    __slots__ = ("schema", "data", "settings", "energy")

    def __init__(self, schema: Schema, data: np.ndarray, settings: dict | None = None,
                 energy: dict | None = None):
        self.schema = schema
        self.data = np.asarray(data, dtype=float).reshape(-1, schema.n_columns)
        self.settings = dict(settings or {})
        self.energy = dict(energy or {})

    def __len__(self) -> int:
        return self.data.shape[0]

    def sample(self, i: int) -> Sample:
        """Row ``i`` as a Sample (a copy)."""
        return Sample(self.schema, self.data[i].copy())

    def window(self, mask) -> "Trace":
        """The rows selected by a boolean mask or index array (a copy)."""
        return Trace(self.schema, self.data[mask], self.settings, self.energy)

    @property
    def quasi_static_cutoff_hz(self) -> float:
        """Cut-off of the quasi-static low-pass [Hz] (``settings``), NaN if unset."""
        return float(self.settings.get("quasi_static_cutoff_hz", float("nan")))

    def __repr__(self) -> str:
        n = len(self)
        span = f"{self.data[0, 0]:.4g}..{self.data[-1, 0]:.4g} s" if n else "empty"
        return f"Trace({n} samples, {span})"


def absent(data, name: str) -> bool:
    """True when channel ``name`` of a Trace or Sample is not measured: no
    columns (an optional channel not carried) or every value NaN."""
    x = np.asarray(getattr(data, name), dtype=float)
    return x.size == 0 or bool(np.all(np.isnan(x)))


def empty_rows(schema: Schema, n: int) -> np.ndarray:
    """(n, schema.n_columns) zeros: a buffer of rows."""
    return np.zeros((int(n), schema.n_columns))
