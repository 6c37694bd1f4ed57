"""Checks of the ROS graph a node joins (ROS shell code, no physics).

A second plant on the same domain (a second ``ros2 run mrdrive_sim plant``
or a second ``mrdrive run``) is not an error DDS reports: both are
``/plant``, ``/clock`` alternates between them and each accepts commands
computed from the other's states.  :func:`duplicate_clock_source` names
such a conflict so that the plant can refuse to start.
:func:`subscribing_nodes` counts the nodes (not the subscriptions) behind a
topic's subscriptions, for the plant's ``min_subscribers``.
"""
from __future__ import annotations


def _full_name(name: str, namespace: str) -> str:
    return (namespace.rstrip("/") + "/" + name) if namespace != "/" else "/" + name


#: what rmw reports for an endpoint whose node is not known yet (its
#: participant's entity info has not arrived)
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"


def subscribing_nodes(infos) -> int:
    """How many distinct nodes the subscriptions ``infos`` belong to.

    ``infos``: the endpoints of ``get_subscriptions_info_by_topic`` (anything
    with ``node_name`` and ``node_namespace``).  A node with two
    subscriptions counts once, and so does a node that re-created its
    subscription while discovery still lists the old one.  A subscription
    whose node is not identified yet (:data:`UNKNOWN_NODE`, discovery in
    progress) is not counted: its node counts once discovery names it.
    """
    return len({_full_name(i.node_name, i.node_namespace) for i in infos
                if i.node_name != UNKNOWN_NODE})


def duplicate_clock_source(node, clock_topic: str = "/clock",
                           unknown_too: bool = True) -> str | None:
    """Why ``node`` must not run as the clock of this domain, or None.

    A conflict is another node with ``node``'s fully qualified name, or a
    publisher of ``clock_topic`` belonging to another node.  A publisher
    whose node is not known yet (discovery in progress) counts only with
    ``unknown_too``.  The graph is what discovery has seen so far; a process
    killed (SIGKILL) less than the DDS lease duration ago (about 20 s) is
    still in it.
    """
    me = _full_name(node.get_name(), node.get_namespace())
    names = [_full_name(n, ns) for n, ns in node.get_node_names_and_namespaces()]
    where = f"on ROS_DOMAIN_ID {node.context.get_domain_id()}"
    hint = ("run one plant per domain (ROS_DOMAIN_ID) or stop the other one; a process "
            "killed less than ~20 s ago may still be listed")
    if names.count(me) > 1:
        return f"another node named {me} is already running {where}: {hint}"
    others = set()
    for info in node.get_publishers_info_by_topic(clock_topic):
        if info.node_name == UNKNOWN_NODE:
            if unknown_too:
                others.add("a node not identified yet")
            continue
        name = _full_name(info.node_name, info.node_namespace)
        if name != me:
            others.add(name)
    if others:
        return (f"{clock_topic} is already published by {sorted(others)} {where}: "
                f"two clocks on one domain make time jump; {hint}")
    return None
