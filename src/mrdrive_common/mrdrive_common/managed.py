"""Managed (lifecycle) nodes of mrdrive: transitions that report, and autostart.

The plant and the recorder are ``rclpy.lifecycle.LifecycleNode`` s (the
states and what each transition does: docs/nodes.md).  ``ros2 run`` starts
them straight to *active* (parameter ``autostart``, default true), so
nothing changes for a user who does not manage them; with
``autostart:=false`` they wait in *unconfigured* for ``ros2 lifecycle set``
or a lifecycle manager, as a real-rig driver would.

rclpy turns an exception in a transition callback into a silent ERROR;
:meth:`ManagedNode.run_transition` logs it instead (a ConfigError as the
one-line "invalid configuration" of every node, anything else with its
traceback) and keeps it, so that an autostart raises it like a plain node
would (exit code 2 for a ConfigError).
"""
from __future__ import annotations

import traceback

from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

from mrdrive_common.params import Param
from mrdrive_common.config_errors import ConfigError, log_config_error

AUTOSTART = Param("autostart", True, "configure and activate at start-up (what `ros2 run` "
                  "users expect); false: wait in 'unconfigured' for a lifecycle manager "
                  "(`ros2 lifecycle set`)", read_only=True)

SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE


class ManagedNode(LifecycleNode):
    """A LifecycleNode whose transitions log their errors (see module doc).

    A subclass writes the bodies only: :meth:`do_configure` and
    :meth:`do_activate` (raise ConfigError to refuse, logged in one line),
    :meth:`activation_refused` (a reason not to activate now, or None),
    :meth:`do_deactivate` and :meth:`release`; the ``on_*`` callbacks of
    rclpy, the logging and the lifecycle publishers' (de)activation are
    here, once."""

    _transition_error: BaseException | None = None

    # -- the bodies (overridden) ----------------------------------------------------
    def do_configure(self) -> None:
        """Build what the node runs with (publishers, the device, the file)."""

    def activation_refused(self) -> str | None:
        """Why the node must not be activated now (None: it may)."""
        return None

    def do_activate(self) -> None:
        """Start the work (the lifecycle publishers are active already)."""

    def do_deactivate(self) -> None:
        """Hold the work (before the lifecycle publishers are deactivated)."""

    # -- rclpy's transition callbacks ------------------------------------------------
    def on_configure(self, state):
        return self.run_transition("configure", self.do_configure)

    def on_activate(self, state):
        why = self.activation_refused()
        if why is not None:
            return self.refuse("activate", why)
        # the lifecycle publishers first: do_activate may publish at once
        # (a resumed lockstep driver sends its pending state again)
        super().on_activate(state)
        result = self.run_transition("activate", self.do_activate)
        if result != SUCCESS:
            super().on_deactivate(state)
        return result

    def on_deactivate(self, state):
        self.do_deactivate()
        return super().on_deactivate(state)

    def run_transition(self, what: str, fn) -> TransitionCallbackReturn:
        """Run ``fn()`` as the body of transition ``what``: SUCCESS, FAILURE
        (ConfigError: the node stays in its state) or ERROR (anything else)."""
        try:
            fn()
        except ConfigError as exc:
            log_config_error(self, exc)
            self._transition_error = exc
            return FAILURE
        except Exception as exc:  # a bug: rclpy would swallow it
            self.get_logger().error(f"{what} failed: {exc!r}\n{traceback.format_exc()}")
            self._transition_error = exc
            return TransitionCallbackReturn.ERROR
        return SUCCESS

    def refuse(self, what: str, why: str) -> TransitionCallbackReturn:
        """Refuse transition ``what`` (the node stays where it is), logged."""
        self.get_logger().error(f"{what} refused: {why}")
        self._transition_error = ConfigError(why)
        self._transition_error.logged = True
        return FAILURE

    def release(self) -> None:
        """Free what configure built (cleanup, shutdown and error call it)."""

    def on_cleanup(self, state):
        self.release()
        return super().on_cleanup(state)

    def on_shutdown(self, state):
        self.release()
        return super().on_shutdown(state)

    def on_error(self, state):
        self.release()  # back to unconfigured
        return SUCCESS

    def destroy_node(self) -> None:
        """Destroy the node and its lifecycle state machine.

        rclpy's LifecycleNode does not destroy its state machine, which holds
        the rcl node: the node stays on the DDS graph (listed by every peer
        of its domain) until the Python object is garbage collected.  A plant
        destroyed in a process that goes on, such as a test, would then be
        "another /plant" on its domain for the next one."""
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()

    def lifecycle_state(self) -> str:
        """Label of the current lifecycle state (unconfigured, inactive, active, ...)."""
        return self._state_machine.current_state[1]

    def autostart(self) -> None:
        """configure, then activate; raise the error of the one that failed."""
        for name, trigger in (("configure", self.trigger_configure),
                              ("activate", self.trigger_activate)):
            self._transition_error = None
            if trigger() != SUCCESS:
                raise self._transition_error or ConfigError(f"lifecycle transition {name} "
                                                            "failed")
