"""Warm starts of the installed node executables, for tests that start many.

A node process spends its first seconds importing and, for the plant,
compiling the kernels (about 8 s here).  This fork server does that once:
it imports the node modules of the installed workspace, compiles the plant
kernels, and then forks one child per request.  A child is a fresh node
process in every respect the tests look at: it starts its own session,
gets its own stdout/stderr file, environment (ROS_DOMAIN_ID) and signal
dispositions (SIGINT default or inherited *ignored*, as a background job of
a non-interactive shell gets it), and runs the executable's ``main()``
exactly as ``ros2 run`` does, from rclpy.init to the interpreter's normal
exit (so warnings printed at exit are in its output too).  The server never
imports rclpy's node machinery and runs single-threaded (OpenBLAS without
worker threads), so nothing but its one thread exists when it forks.

Protocol (one JSON object per line): the client writes
``{"id", "module", "argv", "log", "env", "sigint_ignored"}``; the server
answers ``{"started": id, "pid": pid}`` and, when a child exits,
``{"exit": pid, "code": code}``.

Server: ``python warm_start.py`` (the installed workspace on PYTHONPATH).
Client: :class:`WarmStarter`.
"""
from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

NODE_MODULES = {
    "plant": "mrdrive_sim.plant_node",
    "estimator": "mrdrive_controller.estimator_node",
    "controller": "mrdrive_controller.controller_node",
    "recorder": "mrdrive_common.recorder_node",
    "replayer": "mrdrive_common.replayer_node",
}


# -- server --------------------------------------------------------------
def _warm() -> None:
    """Import and compile the ROS-free core only.  Nothing of rclpy is
    imported before a fork: a child of a process that had imported
    ``rclpy.node`` crashes (SIGSEGV) at exit once it created a lifecycle
    node (rclpy 9.1.2), and a fresh node process imports rclpy itself."""
    from importlib import resources

    from mrdrive_core.control.controllers import control_setup
    from mrdrive_core.model.rig import load_rig
    from mrdrive_core.plant.plant import Plant

    rig = load_rig(str(resources.files("mrdrive_core") / "rigs" / "nominal.yaml"))
    Plant(rig, model="hybrid").warm_up()   # the compiled kernels are inherited
    control_setup(rig)
    assert not any(m == "rclpy" or m.startswith("rclpy.") for m in sys.modules)


def _child(req: dict, started_fd: int) -> None:
    """In the forked child: become the node process (never returns)."""
    os.setsid()
    os.write(started_fd, b"1")  # in its own process group: it can be signalled
    os.close(started_fd)
    fd = os.open(req["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT,
                  signal.SIG_IGN if req.get("sigint_ignored") else signal.default_int_handler)
    os.environ.update(req.get("env", {}))
    import faulthandler

    faulthandler.enable()  # a crash shows where (in the child's log)
    sys.argv = list(req["argv"])
    import importlib

    module = importlib.import_module(req["module"])
    code = 0
    try:
        module.main()  # sys.exit(run_node(...))
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:
        import traceback

        traceback.print_exc()
        code = 1
    # what a fresh interpreter would still print on its way out: warnings of
    # objects collected now (e.g. "coroutine ... was never awaited"); the
    # teardown of the modules inherited from the server (numba, LLVM: about
    # 0.7 s) is skipped
    import gc

    gc.collect()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _threads() -> int:
    return len(os.listdir("/proc/self/task"))


def serve() -> None:
    _warm()
    # fork() copies only the calling thread: with another thread holding a lock
    # a child could hang; numpy's and scipy's OpenBLAS start one each unless
    # OPENBLAS_NUM_THREADS=1 (WarmStarter sets it)
    if _threads() != 1:
        raise SystemExit(f"warm_start: {_threads()} threads after warming up; need 1 to fork")
    print(json.dumps({"ready": os.getpid()}), flush=True)
    pending = b""  # requests are read unbuffered: select() sees every one
    alive: set[int] = set()
    while True:
        while True:  # reap
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                break
            if pid == 0:
                break
            alive.discard(pid)
            print(json.dumps({"exit": pid, "code": os.waitstatus_to_exitcode(status)}),
                  flush=True)
        ready, _, _ = select.select([0], [], [], 0.02)
        if not ready:
            continue
        chunk = os.read(0, 65536)
        if not chunk:  # the client is gone: so are its nodes
            for pid in alive:
                try:
                    os.killpg(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            return
        pending += chunk
        while b"\n" in pending:
            line, pending = pending.split(b"\n", 1)
            req = json.loads(line)
            sys.stdout.flush()
            r, w = os.pipe()
            pid = os.fork()
            if pid == 0:
                os.close(r)
                _child(req, w)
            os.close(w)
            os.read(r, 1)  # the child's setsid() is done (or it died)
            os.close(r)
            alive.add(pid)
            print(json.dumps({"started": req["id"], "pid": pid}), flush=True)


# -- client --------------------------------------------------------------
class WarmProc:
    """A node process started by the fork server."""

    def __init__(self, starter: "WarmStarter", name: str, pid: int, log: Path):
        self.starter, self.name, self.pid, self.log_path = starter, name, pid, log

    def alive(self) -> bool:
        return self.pid not in self.starter.codes

    def signal(self, sig: int) -> None:
        try:
            os.killpg(self.pid, sig)
        except ProcessLookupError:
            pass

    def wait(self, timeout: float) -> int:
        """The exit code; TimeoutError after ``timeout`` (quiet machine), scaled."""
        from tests.timing import deadline as scaled

        timeout = scaled(timeout)
        deadline = time.monotonic() + timeout
        with self.starter.cond:
            while self.alive():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"{self.name} (pid {self.pid}) did not exit within "
                                       f"{timeout} s:\n{self.log()[-2000:]}")
                self.starter.cond.wait(left)
        return self.starter.codes[self.pid]

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""


class WarmStarter:
    """Client of the fork server: ``start(node, ros_args, log, env)``."""

    def __init__(self, env: dict, timeout: float = 180.0):
        env = dict(env, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")  # no threads: see serve()
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve())],
                                     env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, bufsize=1, start_new_session=True)
        self.cond = threading.Condition()
        self.codes: dict[int, int] = {}
        self.started: dict[int, int] = {}
        self.children: list[WarmProc] = []
        self._ids = 0
        self._ready = False
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        from tests.timing import deadline as scaled

        deadline = time.monotonic() + scaled(timeout)
        with self.cond:
            while not self._ready:
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("the warm-start server did not come up")
                self.cond.wait(0.5)

    def _read(self) -> None:
        for line in self.proc.stdout:
            try:
                msg = json.loads(line)
            except ValueError:
                continue
            with self.cond:
                if "ready" in msg:
                    self._ready = True
                elif "started" in msg:
                    self.started[msg["started"]] = msg["pid"]
                elif "exit" in msg:
                    self.codes[msg["exit"]] = msg["code"]
                self.cond.notify_all()

    def start(self, node: str, ros_args: list[str], log: Path, env: dict | None = None,
              sigint_ignored: bool = False) -> WarmProc:
        Path(log).write_text("")
        with self.cond:
            self._ids += 1
            rid = self._ids
            req = {"id": rid, "module": NODE_MODULES[node], "argv": [node, "--ros-args",
                                                                     *ros_args],
                   "log": str(log), "env": env or {}, "sigint_ignored": sigint_ignored}
            self.proc.stdin.write(json.dumps(req) + "\n")
            self.proc.stdin.flush()
            while rid not in self.started:
                if not self.cond.wait(30):
                    raise RuntimeError("the warm-start server does not answer")
            child = WarmProc(self, node, self.started[rid], Path(log))
        self.children.append(child)
        return child

    def stop_started_since(self, n: int) -> None:
        """Stop the children started after the first ``n`` that still run
        (SIGINT, then SIGKILL): a test leaves no node behind on its domain."""
        for c in self.children[n:]:
            if c.alive():
                c.signal(signal.SIGINT)
                try:
                    c.wait(10)
                except TimeoutError:
                    c.signal(signal.SIGKILL)
                    c.wait(5)

    def close(self) -> None:
        for c in self.children:
            if c.alive():
                c.signal(signal.SIGKILL)
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(5)


if __name__ == "__main__":
    serve()
