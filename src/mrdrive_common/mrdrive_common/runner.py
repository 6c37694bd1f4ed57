"""Small helpers shared by the mrdrive nodes (ROS shell code only, no physics).

:func:`run_node` is the ``main`` of every mrdrive executable.  Its shutdown
order is what makes a stop clean (exit 0, nothing published or logged on a
dead context):

1. rclpy is initialised *without* its signal handlers; SIGINT and SIGTERM
   are handled here (also when the process inherited SIGINT ignored, as a
   background job of a non-interactive shell does).  rclpy's own handler
   shuts the context down asynchronously, so a timer running at that moment
   published on an invalid context ("RCLError: Failed to publish") and the
   log lines of the shutdown could not reach /rosout.
2. A signal while the node is being built aborts the build at once; a
   signal while spinning only sets a flag, checked between callbacks (a
   callback always runs to its end).
3. Then, with the context still valid: the node's ``close()`` (it may log),
   the node leaves the executor, the node is destroyed, and only then
   rclpy is shut down.  Nothing is logged after that.
"""
from __future__ import annotations

import signal
import sys
import time
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.subscription import Subscription

#: longest wait between two checks of the stop flag while spinning [s]
SPIN_PERIOD_S = 0.1
#: after a start-up error, how long at most the node stays up so that its
#: ERROR line (transient local on /rosout) reaches a console being discovered
#: (ended 0.3 s after a /rosout subscriber is seen) [s]
ERROR_LINGER_S = 1.5


class ConfigError(ValueError):
    """An invalid start-up configuration; the message names the parameter.

    ``logged`` is set once the message went through the node's logger."""

    logged: bool = False


def log_config_error(node: Node, exc: ConfigError) -> ConfigError:
    """Log ``exc`` through ``node``'s logger (stderr and /rosout), once."""
    if not exc.logged:
        node.get_logger().error(f"invalid configuration: {exc}")
        exc.logged = True
    return exc


def reports_config_errors(init):
    """Decorator of a node's ``__init__``: a ConfigError raised while the node
    is being built is logged through the node's logger (so it reaches
    /rosout) before it propagates to :func:`run_node` (exit code 2); the
    half-built node travels with it (``exc.node``) to be destroyed there."""
    import functools

    @functools.wraps(init)
    def wrapper(self, *args, **kwargs):
        try:
            init(self, *args, **kwargs)
        except ConfigError as exc:
            try:
                self.get_logger()
            except Exception:  # the rclpy node itself was not created
                raise exc from None
            exc.node = self
            raise log_config_error(self, exc) from None

    return wrapper


class StopRequest:
    """SIGINT / SIGTERM handling of one node process.

    While the node is being built a signal raises KeyboardInterrupt (the
    build is abandoned); once spinning it only sets ``requested``.  A
    second signal while a stop is pending raises KeyboardInterrupt (a stuck
    callback can still be interrupted)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested = False
        self.spinning = False
        self.signal_name = None   # the first signal received (SIGINT, SIGTERM)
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
    """Init rclpy, build the node, spin until SIGINT/SIGTERM, shut down cleanly.

    ``more``: further node factories, built after the first and spun in the
    same executor, in one process (e.g. estimator and controller together).

    Returns the process exit code: 0 on a clean stop (also when stopped
    during start-up), the node's own code when it finishes its job
    (``SystemExit``), 2 when the start-up configuration is invalid (the
    message is logged through the node's logger, hence also on /rosout).
    """
    stop = StopRequest()
    stop.install()
    try:
        try:
            rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        except KeyboardInterrupt:
            return 0
        except Exception as exc:  # unparsable --ros-args (rcl reports which rule)
            print(f"[ERROR] invalid arguments: {exc}", file=sys.stderr, flush=True)
            return 2
        from mrdrive_common.profiling import profiled_process

        with profiled_process():  # only with MRDRIVE_PROFILE_DIR set
            return _build_and_spin((factory, *more), stop)
    finally:
        stop.restore()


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
            for node in nodes:
                apply_scheduling(node)
            stop.spinning = True
            # a node that finished its job sets ``exit_code`` (raising
            # SystemExit in a callback works with rclpy's own executor only)
            drain = LostEventDrain(nodes) if _is_events(executor) else None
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


#: environment variable choosing the executor of every mrdrive node process:
#: "single" (rclpy's SingleThreadedExecutor) or "events" (rclpy's
#: experimental EventsExecutor, in C++: about half the CPU per message,
#: docs/performance.md)
EXECUTOR_ENV = "MRDRIVE_EXECUTOR"
DEFAULT_EXECUTOR = "events"


def without_default_qos_event_handlers() -> None:
    """From now on, publishers and subscriptions of this process get no QoS
    event handlers unless they ask for some.

    rclpy gives every publisher and subscription two by default (a warning
    on an incompatible QoS or type of a matched peer).  With the
    EventsExecutor each is a Fast DDS listener callback, and destroying one
    while discovery events arrive races with it (rclpy#1644, rclcpp#2437):
    under load a node process then ended with SIGSEGV in ``destroy_node``
    (two processes) or hung there (one) in 2 of 10 runs of
    tests/ros/test_shutdown.py (60 stops each), and in none of 6 runs
    without the handlers (docs/nodes.md).  Their warnings (a peer offering
    an incompatible QoS or type) come from :class:`QosWatch` instead.
    """
    import functools

    import rclpy.node
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks

    rclpy.node.PublisherEventCallbacks = functools.partial(PublisherEventCallbacks,
                                                           use_default_callbacks=False)
    rclpy.node.SubscriptionEventCallbacks = functools.partial(SubscriptionEventCallbacks,
                                                              use_default_callbacks=False)


def _is_events(executor) -> bool:
    return not isinstance(executor, SingleThreadedExecutor)


class LostEventDrain:
    """Messages whose "new message" event the EventsExecutor lost, taken
    and handled by polling the subscriptions.

    Under heavy discovery churn a subscription of an EventsExecutor node
    sometimes never dispatched again although its publisher was matched
    (tests/ros/test_shutdown.py: a controller idle in ``spin_once`` for 90 s,
    publisher and subscriber matched both ways).  :meth:`poll` takes what is
    still waiting on every subscription when the executor was idle for a
    whole spin period (nothing was dispatched, so a waiting message lost its
    event), and at least every ``every_s`` otherwise.  When the executor has
    the message's event queued, the poll handles the message first and the
    event then finds nothing: no message is handled twice or dropped.
    ``recovered`` counts the messages found on an idle executor (lost
    events, or rarely one that came as the wait ended); the first is logged.
    """

    def __init__(self, nodes, every_s: float = 1.0):
        self.nodes, self.every_s = list(nodes), every_s
        self.recovered = 0
        self._next = time.monotonic() + every_s

    def poll(self, idle: bool) -> None:
        now = time.monotonic()
        if not idle and now < self._next:
            return
        self._next = now + self.every_s
        for node in self.nodes:
            for sub in list(node.subscriptions):
                self._drain(node, sub, idle)

    def _drain(self, node, sub, idle: bool) -> None:
        while True:
            try:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
            except _rclpy.InvalidHandle:   # destroyed meanwhile
                return
            if taken is None:
                return
            if idle:
                self.recovered += 1
                if self.recovered == 1:
                    node.get_logger().warning(
                        f"events executor: a message on {sub.topic_name} waited while the "
                        "executor was idle (its event was lost, or it came as the wait "
                        "ended); taken by polling")
            if sub._callback_type == Subscription.CallbackType.MessageOnly:
                sub.callback(taken[0])
            else:
                sub.callback(*taken)


class QosWatch:
    """rclpy's warnings on an incompatible peer, by graph inspection, for the
    nodes that have no default QoS event handlers
    (:func:`without_default_qos_event_handlers`).

    At ``first_s`` after start-up and then every ``every_s``, :meth:`check`
    compares each publisher and subscription of the nodes with the peers on
    its topic and warns once per peer whose QoS cannot match ours (no
    message would flow between them) or whose type differs.
    """

    def __init__(self, nodes, first_s: float = 1.0, every_s: float = 10.0):
        self.nodes, self.every_s = list(nodes), every_s
        self._next = time.monotonic() + first_s
        self._warned: set = set()

    def poll(self) -> None:
        now = time.monotonic()
        if now >= self._next:
            self._next = now + self.every_s
            self.check()

    def check(self) -> list[str]:
        """The warnings logged by this check (new peers only)."""
        from rclpy.qos import QoSCompatibility, qos_check_compatible

        new = []
        for node in self.nodes:
            ends = [(p, "publisher", node.get_publishers_info_by_topic,
                     node.get_subscriptions_info_by_topic) for p in node.publishers]
            ends += [(s, "subscription", node.get_subscriptions_info_by_topic,
                      node.get_publishers_info_by_topic) for s in node.subscriptions]
            me = (node.get_name(), node.get_namespace())
            for end, kind, ours_of, peers_of in ends:
                try:
                    # our endpoint as the graph has it: the QoS a peer is matched
                    # against (defaults resolved, e.g. deadline 0 -> infinite)
                    ours = [e for e in ours_of(end.topic_name)
                            if (e.node_name, e.node_namespace) == me]
                    peers = peers_of(end.topic_name)
                except Exception:   # destroyed meanwhile
                    continue
                if not ours:
                    continue        # not in the graph yet
                mine = end.msg_type.__module__.split(".")[0] + "/msg/" + end.msg_type.__name__
                for peer in peers:
                    key = (end.topic_name, kind, bytes(peer.endpoint_gid))
                    if key in self._warned or peer.node_name == "_NODE_NAME_UNKNOWN_":
                        continue   # said already, or its node is not identified yet
                    offer, ask = ((ours[0].qos_profile, peer.qos_profile)
                                  if kind == "publisher"
                                  else (peer.qos_profile, ours[0].qos_profile))
                    compat, why = qos_check_compatible(offer, ask)
                    who = f"{peer.node_namespace.rstrip('/')}/{peer.node_name}"
                    text = None
                    if compat == QoSCompatibility.ERROR:
                        text = (f"{kind} on {end.topic_name}: the peer of node {who} has an "
                                f"incompatible QoS, no message will flow between them ({why})")
                    elif peer.topic_type != mine:
                        text = (f"{kind} on {end.topic_name}: the peer of node {who} has type "
                                f"{peer.topic_type}, not {mine}")
                    if text is not None:
                        self._warned.add(key)
                        node.get_logger().warning(text)
                        new.append(text)
        return new


def make_executor():
    """The executor named by MRDRIVE_EXECUTOR (default DEFAULT_EXECUTOR)."""
    import os

    kind = os.environ.get(EXECUTOR_ENV, DEFAULT_EXECUTOR)
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        without_default_qos_event_handlers()
        return EventsExecutor()
    if kind != "single":
        raise ValueError(f"{EXECUTOR_ENV}={kind!r}: expected 'single' or 'events'")
    return SingleThreadedExecutor()


#: environment variable "name=priority,..." (e.g. "plant=20,estimator=10"):
#: the node of that name switches to the SCHED_FIFO real-time policy at that
#: priority (1-99) once it is built, as a rig driver's loop would run
SCHED_ENV = "MRDRIVE_SCHED_FIFO"
#: environment variable: "1" freezes the start-up objects (settle_garbage_collector);
#: default "0", the collector as CPython sets it (docs/performance.md: the
#: freeze saved ~10 % CPU in lockstep but did not reduce realtime skips)
GC_ENV = "MRDRIVE_GC_FREEZE"


def apply_scheduling(node: Node) -> None:
    """SCHED_FIFO for this node if MRDRIVE_SCHED_FIFO names it; a warning
    (not an error) when the system refuses it (no CAP_SYS_NICE)."""
    import os

    spec = dict(kv.split("=", 1) for kv in os.environ.get(SCHED_ENV, "").split(",") if "=" in kv)
    prio = spec.get(node.get_name())
    if prio is None:
        return
    try:
        # every thread of the process (the executor's timer thread and the
        # DDS receive threads wake the loop, not only the main thread)
        tids = [int(t) for t in os.listdir("/proc/self/task")]
        for tid in tids:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(int(prio)))
        node.get_logger().info(f"scheduling: SCHED_FIFO priority {prio} ({len(tids)} threads)")
    except (OSError, ValueError) as exc:
        node.get_logger().warning(f"scheduling: SCHED_FIFO {prio} refused ({exc})")


def settle_garbage_collector() -> None:
    """After start-up: collect once, then freeze what survived (the rig, the
    FRF tables, the compiled kernels, rclpy's entities) into the permanent
    generation, so that the collector's passes while the loop runs do not
    traverse it again.  The young generation keeps CPython's threshold:
    collecting it less often (20 000) made each collection long enough to
    skip realtime states (docs/performance.md)."""
    import gc
    import os

    if os.environ.get(GC_ENV, "0") != "1":
        return
    gc.collect()
    gc.freeze()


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
