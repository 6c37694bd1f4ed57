"""The ``main`` of every mrdrive executable: init, build, spin, clean stop.

:func:`run_node` is that ``main``.  Its shutdown
order is what makes a stop clean (exit 0, nothing published or logged on a
dead context):

1. rclpy is initialised *without* its signal handlers; SIGINT, SIGTERM and
   SIGHUP are handled here (also when the process inherited SIGINT ignored, as a
   background job of a non-interactive shell does).  rclpy's own handler
   shuts the context down asynchronously, so a timer running at that moment
   published on an invalid context ("RCLError: Failed to publish") and the
   log lines of the shutdown could not reach /rosout.  A node started by
   the supervisor of ``mrdrive_launch`` also stops so when that supervisor
   dies (:mod:`mrdrive_common.parent_watch`).
2. A signal while the node is being built aborts the build at once; a
   signal while spinning only sets a flag, checked between callbacks (a
   callback always runs to its end).
3. Then, with the context still valid: the node's ``close()`` (it may log),
   the node leaves the executor, the node is destroyed, and only then
   rclpy is shut down.  Nothing is logged after that.
"""
from __future__ import annotations

import os
import signal
import sys
import time
from typing import Callable, NoReturn

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from mrdrive_core.blas_threads import limit_blas_threads
from mrdrive_common.config_errors import ConfigError, log_config_error
from mrdrive_common.drain import LostEventDrain
from mrdrive_common.executors import is_events, make_executor
from mrdrive_common.gc_freeze import settle_garbage_collector
from mrdrive_common.parent_watch import watch_parent
from mrdrive_common.qos_watch import QosWatch
from mrdrive_common.scheduling import apply_scheduling

#: longest wait between two checks of the stop flag while spinning [s]
SPIN_PERIOD_S = 0.1
#: after a start-up error, how long at most the node stays up so that its
#: ERROR line (transient local on /rosout) reaches a console being discovered
#: (ended 0.3 s after a /rosout subscriber is seen) [s]
ERROR_LINGER_S = 1.5


class StopRequest:
    """SIGINT / SIGTERM / SIGHUP handling of one node process.

    While the node is being built a signal raises KeyboardInterrupt (the
    build is abandoned); once spinning it only sets ``requested``.  A
    second signal while a stop is pending raises KeyboardInterrupt (a stuck
    callback can still be interrupted)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self) -> None:
        self.requested = False
        self.spinning = False
        self.signal_name = None   # the first signal received (SIGINT, SIGTERM, SIGHUP)
        self._previous = {}

    def install(self) -> None:
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        self._previous.clear()

    def _handle(self, signum, frame) -> None:
        if self.signal_name is None:
            self.signal_name = signal.Signals(signum).name
        if self.spinning and not self.requested:
            self.requested = True
            return
        self.requested = True
        raise KeyboardInterrupt


def run_node(factory: Callable[[], Node], args=None, *more: Callable[[], Node]) -> int:
    """Init rclpy, build the node, spin until a stop signal, shut down cleanly.

    ``more``: further node factories, built after the first and spun in the
    same executor, in one process (e.g. estimator and controller together).

    Returns the process exit code: 0 on a clean stop (also when stopped
    during start-up), the node's own code when it finishes its job
    (``SystemExit``), 2 when the start-up configuration is invalid (the
    message is logged through the node's logger, hence also on /rosout).
    """
    stop = StopRequest()
    stop.install()
    watch_parent()   # only when started by mrdrive_launch's supervisor
    try:
        try:
            rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        except KeyboardInterrupt:
            return 0
        except Exception as exc:  # unparsable --ros-args (rcl reports which rule)
            print(f"[ERROR] invalid arguments: {exc}", file=sys.stderr, flush=True)
            return 2
        try:
            limit_blas_threads()   # one BLAS thread per node (mrdrive_core.blas_threads)
        except ValueError as exc:
            print(f"[ERROR] {exc}", file=sys.stderr, flush=True)
            return 2
        from mrdrive_common.profiling import profiled_process

        with profiled_process():  # only with MRDRIVE_PROFILE_DIR set
            return _build_and_spin((factory, *more), stop)
    finally:
        stop.restore()


def exit_process(code: int) -> NoReturn:
    """End a node process with ``code`` once :func:`run_node` has returned
    (the node closed, destroyed, rclpy and its logging shut down).

    What a normal interpreter exit would still print (warnings of objects
    collected now) is printed and stdio flushed; then the process ends at
    once (``os._exit``).  The interpreter's own finalization (module
    teardown: numba, LLVM, the DDS library's threads) took 1.5-3.5 s on a
    loaded 2-core machine, so an interrupted ``mrdrive run`` kept its node
    processes, and the domain lock they inherit, that long after every node
    had stopped (issue 24: no node left within 2 s of a SIGHUP)."""
    import gc

    gc.collect()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):   # a closed or broken stream: nothing to keep
            pass
    os._exit(code)


def _exit_code(nodes) -> int | None:
    """The ``exit_code`` of the first node that finished its job, or None."""
    return next((n.exit_code for n in nodes if getattr(n, "exit_code", None) is not None), None)


def _build_and_spin(factories, stop: StopRequest) -> int:
    nodes = []       # the nodes built by the factories (in one executor)
    failed = None    # a node whose start-up failed (destroyed, never closed)
    code = 0
    executor = make_executor()
    try:
        try:
            for factory in factories:
                nodes.append(factory())
                executor.add_node(nodes[-1])
            settle_garbage_collector()
            limit_blas_threads()      # the libraries the nodes' start-up loaded too
            apply_scheduling(nodes)   # SCHED_FIFO by default for the loop's nodes
            stop.spinning = True
            # a node that finished its job sets ``exit_code`` (raising
            # SystemExit in a callback works with rclpy's own executor only)
            drain = LostEventDrain(nodes) if is_events(executor) else None
            qos_watch = QosWatch(nodes) if drain is not None else None
            while not stop.requested and _exit_code(nodes) is None:
                t_spin = time.monotonic()
                executor.spin_once(timeout_sec=SPIN_PERIOD_S)
                if drain is not None:
                    drain.poll(idle=time.monotonic() - t_spin >= 0.9 * SPIN_PERIOD_S)
                    qos_watch.poll()
            if _exit_code(nodes) is not None:
                code = _exit_code(nodes)
        except ConfigError as exc:
            code = 2
            failed = getattr(exc, "node", None) or (nodes[-1] if nodes else None)
            if failed is not None:
                log_config_error(failed, exc)
                _linger(failed, stop)
            else:
                print(f"[ERROR] invalid configuration: {exc}", file=sys.stderr, flush=True)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except SystemExit as exc:  # a node that finished its job
            code = exc.code if isinstance(exc.code, int) else 0
        stop.spinning = False
        stop.requested = True  # from here on a signal interrupts the clean-up only
        for node in nodes if failed is None else ():
            # why the node stops, for its statistics line (close() may read it)
            node.stop_reason = stop.signal_name or ("finished" if code == 0 else f"exit {code}")
            closer = getattr(node, "close", None)
            if closer is not None:
                closer()
    except KeyboardInterrupt:  # a second signal during the clean-up
        pass
    finally:
        try:
            for node in nodes:
                executor.remove_node(node)
            executor.shutdown(timeout_sec=1.0)
            for n in {id(x): x for x in (*nodes, failed) if x is not None}.values():
                n.destroy_node()
        finally:
            rclpy.try_shutdown()
    return code


def _linger(node: Node, stop: StopRequest) -> None:
    """Keep a failed node up a moment, so that its ERROR line (transient
    local on /rosout) reaches a console or a test being discovered: until
    a /rosout subscriber has been matched for 0.3 s, at most ERROR_LINGER_S;
    a signal ends it early."""
    t0 = time.monotonic()
    end = t0 + ERROR_LINGER_S
    stop.spinning = True
    while not stop.requested and time.monotonic() < end:
        if end - t0 >= ERROR_LINGER_S and node.count_subscribers("/rosout") > 0:
            end = min(end, time.monotonic() + 0.3)
        time.sleep(0.02)
