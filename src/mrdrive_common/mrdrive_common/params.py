"""Declared, validated node parameters (ROS shell code, no physics).

Every parameter carries a descriptor whose description states its unit and
range.  Invalid start-up values raise :class:`ConfigError` naming the
parameter; invalid run-time changes are refused with the same message.
A parameter that is read at start-up only is ``read_only`` in its
descriptor, so ``ros2 param set`` is refused instead of pretending to work;
every other parameter's change takes effect (the values dict returned by
:func:`declare_all` follows it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import InvalidParameterValueException

from mrdrive_common.config_errors import ConfigError


@dataclass(frozen=True)
class Param:
    """One parameter: name, default, description (with unit), optional range/choices;
    ``read_only``: read at start-up only (``ros2 param set`` is refused)."""

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: Sequence[str] | None = None
    read_only: bool = False


def _descriptor(p: Param) -> ParameterDescriptor:
    d = ParameterDescriptor(description=p.description, read_only=p.read_only)
    if p.choices:
        d.additional_constraints = "one of: " + ", ".join(p.choices)
        # `-p mode:=off` arrives as YAML bool false: accept it, see as_choice()
        d.dynamic_typing = True
    if p.lo is not None and p.hi is not None:
        if isinstance(p.default, bool):
            pass
        elif isinstance(p.default, int):
            d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi), step=0)]
        elif isinstance(p.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(p.lo),
                                                         to_value=float(p.hi), step=0.0)]
    return d


def as_choice(value: Any) -> Any:
    """YAML turns the word off/on into a bool: map it back to the word."""
    if isinstance(value, bool):
        return "on" if value else "off"
    return value


def check(p: Param, value: Any) -> str | None:
    """Return why ``value`` is invalid for ``p`` (None when it is valid)."""
    if p.choices is not None:
        value = as_choice(value)
    if p.choices is not None and value not in p.choices:
        return f"parameter '{p.name}': {value!r} is not one of {list(p.choices)}"
    if isinstance(value, float) and not math.isfinite(value):
        return f"parameter '{p.name}': {value!r} is not a finite number"
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if p.lo is not None and value < p.lo:
            return f"parameter '{p.name}': {value!r} is below its minimum {p.lo}"
        if p.hi is not None and value > p.hi:
            return f"parameter '{p.name}': {value!r} is above its maximum {p.hi}"
    return None


def declare_all(node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare ``params`` on ``node`` and return their values; ConfigError if invalid.

    The returned dict is kept up to date: an accepted run-time change of a
    parameter that is not read-only is written into it (rclpy refuses a
    change of a read-only one before any callback runs)."""
    values = {}
    for p in params:
        try:
            value = node.declare_parameter(p.name, p.default, _descriptor(p)).value
        except InvalidParameterValueException as exc:
            raise ConfigError(f"parameter '{p.name}': {exc}") from None
        except Exception as exc:  # wrong type from a params file, ...
            raise ConfigError(f"parameter '{p.name}': {exc}") from None
        why = check(p, value)
        if why:
            raise ConfigError(why)
        values[p.name] = as_choice(value) if p.choices is not None else value
    by_name = {p.name: p for p in params}

    def on_set(changes):
        for c in changes:
            p = by_name.get(c.name)
            if p is None:
                continue
            why = check(p, c.value)
            if why:
                return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    def after_set(changes):
        for c in changes:
            p = by_name.get(c.name)
            if p is not None and not p.read_only:
                values[p.name] = as_choice(c.value) if p.choices is not None else c.value

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(after_set)
    return values


def refuse_sim_time(node, why: str) -> None:
    """Make ``use_sim_time`` true impossible on ``node`` (e.g. the plant, which
    publishes the clock): ConfigError at start-up, a refused set with
    ``why`` as the reason at run time."""
    if node.get_parameter("use_sim_time").value is True:
        raise ConfigError(f"parameter 'use_sim_time': {why}")
    # what `ros2 param describe` shows (the constraint is enforced below)
    node.set_descriptor("use_sim_time", ParameterDescriptor(
        type=ParameterType.PARAMETER_BOOL, description="use /clock as the node's time: must stay false here",
        additional_constraints=f"false only: {why}"))

    def on_set(changes):
        for c in changes:
            if c.name == "use_sim_time" and c.value is True:
                return SetParametersResult(successful=False,
                                           reason=f"parameter 'use_sim_time': {why}")
        return SetParametersResult(successful=True)

    # added after the node's time source: rclpy calls the newest callback
    # first, so the time source never sees a refused change
    node.add_on_set_parameters_callback(on_set)


def refuse_after_start(node, names: Sequence[str], started: Callable[[], bool],
                       what: str) -> None:
    """Refuse ``ros2 param set`` of the start-up parameters ``names`` once
    ``started()`` is true (they would be accepted and do nothing), with
    ``what`` (e.g. "the replay has started") in the reason."""
    names = frozenset(names)

    def on_set(changes):
        if started():
            for c in changes:
                if c.name in names:
                    return SetParametersResult(
                        successful=False,
                        reason=f"parameter '{c.name}' acts at start-up only and {what}")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)


def resolve_rig(name_or_path: str) -> str:
    """Path of a rig file: an existing path, or a rig installed with mrdrive_core.

    Installed rigs are found through the ament index
    (``share/mrdrive_core/rigs/<name>.yaml``); without an ament install the
    package's bundled copy is used.
    """
    from pathlib import Path

    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") and p.is_file():
        return str(p.resolve())
    try:
        from ament_index_python.packages import get_package_share_directory

        cand = Path(get_package_share_directory("mrdrive_core")) / "rigs" / f"{name_or_path}.yaml"
        if cand.is_file():
            return str(cand)
    except Exception:  # not in an ament environment
        pass
    from importlib import resources

    cand = resources.files("mrdrive_core") / "rigs" / f"{name_or_path}.yaml"
    if cand.is_file():
        return str(cand)
    raise ConfigError(f"parameter 'rig': {name_or_path!r} is neither a rig file path nor an "
                      "installed rig name")


def load_rig_param(name_or_path: str):
    """The Rig named by a node's ``rig`` parameter; ConfigError naming it if invalid."""
    from mrdrive_core.model.rig import RigError, load_rig

    path = resolve_rig(name_or_path)
    try:
        return load_rig(path)
    except RigError as exc:
        raise ConfigError(f"parameter 'rig': {exc}") from None
