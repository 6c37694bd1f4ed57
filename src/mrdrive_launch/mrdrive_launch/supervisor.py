"""A small process supervisor: start installed node executables, watch, stop.

Used by `mrdrive run` (through :mod:`mrdrive_launch.graph`), the benchmarks
and the launch-free integration tests instead of a launch file.

No child outlives its supervisor for long: each gets the supervisor's pid
in MRDRIVE_PARENT_PID and stops itself, cleanly, once its parent is gone
(:mod:`mrdrive_common.parent_watch`: also after a SIGKILL of the
supervisor).  ``hold_fds`` are inherited by every child: given a domain's
lock (:meth:`mrdrive_launch.domains.DomainClaim.fileno`), the domain stays
claimed until the last child has ended, whatever happens to the
supervisor.  Executables are resolved exactly as ``ros2 run`` resolves them:
``<ament prefix of pkg>/lib/<pkg>/<exe>``.
"""
from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from mrdrive_common.parent_watch import PARENT_ENV


def executable_path(package: str, executable: str) -> Path:
    """Path of ``ros2 run <package> <executable>`` via the ament index."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(package)) / "lib" / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise FileNotFoundError(f"no executable {executable!r} in package {package!r} ({path})")
    return path


def discovery_profile() -> Path:
    """The graph's Fast DDS discovery timing (see the file), as installed
    with ``mrdrive_common``."""
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory("mrdrive_common")) / "config" / "fastdds_discovery.xml"


def loopback_env(domain_id: int | None = None, base: dict | None = None) -> dict:
    """A copy of the environment with DDS on loopback and the given domain
    (and the graph's discovery timing unless FASTDDS_DEFAULT_PROFILES_FILE
    is set)."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if "FASTDDS_DEFAULT_PROFILES_FILE" not in env:
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(discovery_profile())
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


@dataclass
class Managed:
    """One supervised process."""

    name: str
    proc: subprocess.Popen
    log_path: Path | None = None

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log_tail(self, n: int = 20) -> str:
        if self.log_path is None or not self.log_path.exists():
            return ""
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])


@dataclass
class Supervisor:
    """Start processes in their own process groups; stop all of them on exit.

    ``hold_fds``: file descriptors every child inherits (a domain's lock)."""

    env: dict
    log_dir: Path | None = None
    hold_fds: tuple[int, ...] = ()
    procs: list[Managed] = field(default_factory=list)

    def start(self, name: str, package: str, executable: str, args: list[str] | None = None,
              ros_args: list[str] | None = None) -> Managed:
        cmd = [str(executable_path(package, executable))] + list(args or [])
        if ros_args:
            cmd += ["--ros-args", *ros_args]
        return self.start_cmd(name, cmd)

    def start_cmd(self, name: str, cmd: list[str]) -> Managed:
        log_path = None
        out = subprocess.DEVNULL
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            log_path = self.log_dir / f"{name}.log"
            out = open(log_path, "wb")
        env = dict(self.env, **{PARENT_ENV: str(os.getpid())})
        proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True,
                                pass_fds=tuple(self.hold_fds))
        if out is not subprocess.DEVNULL:
            out.close()
        m = Managed(name, proc, log_path)
        self.procs.append(m)
        return m

    def dead(self) -> list[Managed]:
        """Processes that exited although nobody asked them to."""
        return [m for m in self.procs if not m.alive()]

    def stop(self, m: Managed, timeout: float = 10.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL the process group; return its exit code."""
        return self._stop_together([m], timeout)[m.name]

    def stop_all(self, timeout: float = 10.0) -> dict[str, int]:
        """Stop every process at once (an interrupted run: each node shuts down
        beside the others, not after them); return their exit codes."""
        return self._stop_together(list(reversed(self.procs)), timeout)

    @staticmethod
    def _stop_together(procs: list[Managed], timeout: float) -> dict[str, int]:
        """SIGINT to every process group still running, wait up to ``timeout``
        for all of them, then SIGTERM (3 s) and SIGKILL (3 s) to the rest."""
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            running = [m for m in procs if m.proc.poll() is None]
            if not running:
                break
            for m in running:
                try:
                    os.killpg(m.proc.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait
            for m in running:
                try:
                    m.proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        return {m.name: m.proc.wait() for m in procs}

    def __enter__(self) -> "Supervisor":
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()


def wait_until(predicate, timeout: float, poll: float = 0.05, what: str = "condition"):
    """Poll ``predicate`` until truthy or raise TimeoutError after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:.1f} s waiting for {what}")
        time.sleep(poll)
