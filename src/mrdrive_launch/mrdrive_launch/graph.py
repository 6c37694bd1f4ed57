"""Run the node graph once, launch-free: recorder, estimator, controller, plant
(and, with ``live_port``, the Foxglove live viewer).

The installed executables are started by the project's supervisor (the way
``ros2 run`` starts them), the plant last; the run ends when the plant
reaches its duration and exits; then the others are stopped with SIGINT
(the recorder closes its MCAP cleanly).  Used by ``mrdrive run`` (through
:mod:`mrdrive_launch.matrix`), the benchmarks and the integration tests.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from mrdrive_launch.supervisor import Supervisor, loopback_env


class RunFailed(RuntimeError):
    """A run of the graph failed; the message says which process and why."""


@dataclass(frozen=True)
class GraphRun:
    rig: str
    mode: str
    duration_s: float
    time_mode: str
    mcap: Path
    wall_s: float
    log_dir: Path


#: controller modes whose law reads the states only, never the spectra in time:
#: their graph's estimator runs SCHED_OTHER (its ``realtime_scheduling`` false)
STATE_ONLY_MODES = ("receding",)


def estimator_defaults(mode: str, estimator_params: dict | None = None) -> dict:
    """The estimator's parameters of a graph in controller mode ``mode``:
    ``estimator_params``, and ``realtime_scheduling`` false in a mode of
    ``STATE_ONLY_MODES`` unless they set it (in mode receding the estimator's
    spectra are recorded, not read by the controller; at the loop's FIFO
    priority the estimator took the core the decisions needed:
    docs/performance.md, "Realtime receding on the eighth stop's machine")."""
    out = dict(estimator_params or {})
    if mode in STATE_ONLY_MODES:
        out.setdefault("realtime_scheduling", False)
    return out


def run_graph(rig: str, mode: str, duration_s: float, out_dir: Path, *,
              time_mode: str = "lockstep", model: str = "hybrid", domain_id: int | None = None,
              name: str | None = None, timeout_s: float | None = None,
              control_period_s: float = 1e-3, progress=None,
              rig_name: str | None = None, command_every: int = 1,
              plant_params: dict | None = None, combined: bool = False,
              controller_params: dict | None = None,
              lock_fd: int | None = None, live_port: int | None = None,
              estimator_params: dict | None = None) -> GraphRun:
    """One recorded run of the graph; returns where its MCAP and logs are.

    ``rig`` is what the nodes' ``rig`` parameter gets (a bundled name or a
    rig file path); ``rig_name`` the name recorded in the run's metadata
    (default ``rig``).

    ``command_every`` N: one spectrum and one command per N states (the
    plant's ``command_every`` and the estimator's ``decimation``);
    ``plant_params``: further plant parameters {name: value};
    ``controller_params``: further controller parameters {name: value}, e.g.
    ``{"law": "package.module:Class", "law_params": '{"c": 2.0}'}`` for mode
    plugin (strings are passed quoted, as strings); ``combined``:
    estimator and controller in one process (``estimator_controller``);
    ``estimator_params``: further estimator parameters {name: value}.

    ``lock_fd``: the lock of the domain's claim
    (:meth:`mrdrive_launch.domains.DomainClaim.fileno`), inherited by every
    node, so that the domain stays claimed until the last node has ended.

    ``live_port``: also start the Foxglove live viewer (``mrdrive_common
    viewer``, 127.0.0.1 on that port; docs/live-view.md); None: no viewer.

    ``progress(fraction)`` is called while the plant runs, with the fraction
    of the simulated duration done (read from the plant's progress lines).
    """
    # a rig file's stem, not its path: out_dir / "<absolute path>.mcap" would be
    # that absolute path, outside out_dir (two runs of one rig file then met there)
    name = name or f"{Path(rig).stem if Path(rig).suffix in ('.yaml', '.yml') else rig}_{mode}"
    out_dir = Path(out_dir)
    log_dir = out_dir / "logs" / name
    mcap = out_dir / f"{name}.mcap"
    env = loopback_env(domain_id)
    if time_mode == "lockstep":
        # no deadline to keep: the graph's nodes stay SCHED_OTHER (the
        # default SCHED_FIFO is for realtime runs; mrdrive_common.scheduling)
        env.setdefault("MRDRIVE_SCHED_FIFO", "off")
    sim = ["-p", "use_sim_time:=true"]
    config = {"rig_name": rig_name or rig, "mode": mode, "time_mode": time_mode, "duration_s": duration_s,
              "model": model, "control_period_s": control_period_s, "ros_domain_id": domain_id,
              "command_every": command_every}
    if controller_params and controller_params.get("law"):
        config["law"] = controller_params["law"]
    timeout_s = timeout_s or 120.0 + 40.0 * duration_s
    sup = Supervisor(env=env, log_dir=log_dir, hold_fds=() if lock_fd is None else (lock_fd,))
    t0 = time.monotonic()
    try:
        procs = [
            sup.start("recorder", "mrdrive_common", "recorder", ros_args=[
                "-p", f"output:={mcap}", "-p", f"rig:={rig}",
                "-p", f"run_config:='{json.dumps(config)}'"]),
        ]
        ctl = sim + ["-p", f"rig:={rig}", "-p", f"decimation:={command_every}", "-p",
                     f"mode:={mode}",
                     *[a for k, v in (controller_params or {}).items()
                       for a in ("-p", f"{k}:={_param_text(v)}")]]
        est = ctl + [a for k, v in estimator_defaults(mode, estimator_params).items()
                     for a in ("-p", f"{k}:={_param_text(v)}")]
        if combined:
            procs.append(sup.start("estimator_controller", "mrdrive_controller",
                                   "estimator_controller", ros_args=est))
        else:
            procs += [sup.start("estimator", "mrdrive_controller", "estimator", ros_args=est),
                      sup.start("controller", "mrdrive_controller", "controller", ros_args=ctl)]
        if live_port is not None:
            procs.append(sup.start("viewer", "mrdrive_common", "viewer", ros_args=[
                "-p", f"port:={live_port}"]))
        # drive_state's subscribers: recorder, estimator, controller (it checks its
        # mode's needs on the first state, and keeps the subscription in mode
        # feedback only; one process with two nodes counts two), the viewer
        n_sub = 3 + (live_port is not None)
        plant = sup.start("plant", "mrdrive_sim", "plant", ros_args=[
            "-p", f"rig:={rig}", "-p", f"model:={model}", "-p", f"time_mode:={time_mode}",
            "-p", f"duration_s:={duration_s}", "-p", f"min_subscribers:={n_sub}",
            "-p", f"control_period_s:={control_period_s}", "-p", f"command_every:={command_every}",
            *[a for k, v in (plant_params or {}).items() for a in ("-p", f"{k}:={v}")]])
        while plant.alive():
            dead = [m for m in procs if not m.alive()]
            if dead:
                m = dead[0]
                raise RunFailed(f"{name}: {m.name} exited with code {m.proc.returncode} "
                                f"during the run:\n{m.log_tail()}")
            if time.monotonic() - t0 > timeout_s:
                raise RunFailed(f"{name}: plant did not finish within {timeout_s:.0f} s:\n"
                                f"{plant.log_tail()}")
            if progress is not None:
                progress(_plant_progress(plant.log_tail(5)))
            time.sleep(0.1)
        if plant.proc.returncode != 0:
            raise RunFailed(f"{name}: plant exited with code {plant.proc.returncode}:\n"
                            f"{plant.log_tail()}")
        codes = {m.name: sup.stop(m) for m in reversed(procs)}
        bad = {k: c for k, c in codes.items() if c != 0}
        if bad:
            raise RunFailed(f"{name}: unclean shutdown {bad}:\n" + "\n".join(
                m.log_tail() for m in procs if m.name in bad))
    finally:
        sup.stop_all()
    if progress is not None:
        progress(1.0)
    return GraphRun(rig, mode, duration_s, time_mode, mcap, time.monotonic() - t0, log_dir)


def _param_text(value) -> str:
    """A ``-p name:=VALUE`` text: strings single-quoted (YAML), so a JSON
    mapping stays a string parameter."""
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return str(value)


def _plant_progress(tail: str) -> float:
    """Latest ``progress NN %`` of the plant's log (0 before the first)."""
    import re

    found = re.findall(r"progress (\d+) %", tail)
    return int(found[-1]) / 100.0 if found else 0.0
