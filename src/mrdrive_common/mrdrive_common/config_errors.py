"""Invalid start-up configuration of a node: the error, logged once through
the node's logger (stderr and /rosout), and the decorator of a node's
``__init__`` that logs it before :func:`mrdrive_common.node_main.run_node`
turns it into exit code 2."""
from __future__ import annotations

from rclpy.node import Node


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
    /rosout) before it propagates to :func:`mrdrive_common.node_main.run_node`
    (exit code 2); the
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
