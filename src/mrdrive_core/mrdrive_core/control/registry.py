"""The one registry of control laws, and ``MODES``.

Every law, built in or brought by a user, is a class of the protocol of
:mod:`mrdrive_core.control.plugin` named ``package.module:Class``.  The
built-in laws are listed here by that name and loaded by the same loader
(``plugin.load_law_class``) as a plug-in:

=============  ================================================================
``off``        k = 0 exactly, the rings decoupled (the paper's uncontrolled rig)
``passive``    the constant eq. 10 optimum
``semi-active`` eq. 9 solved for every spectrum
``feedback``   the state feedback of ``control.feedback`` (every state's speeds)
``receding``   the receding-horizon law of ``optimal.receding_mode`` (every state's
               speeds and the tool's angle from its index mark; a horizon
               optimised every actuator lag on the plant's model)
=============  ================================================================

``MODES`` (the values of the controller's ``mode`` and of
``DamperCommand.mode``) are these names and ``"plugin"``: the law named by
the controller's ``law`` parameter (``--law`` of ``mrdrive compare``).
Nothing else in the project lists the modes.

A law is named here by its string only (no import), so the registry in
``control`` may name a law of a later stage (``optimal``): it is imported
when a controller of its mode is built.  ``SLOW_LAWS`` are the laws whose
decision takes longer than the graph's control period (1 ms) on this
machine: ``compare`` and ``mrdrive run`` leave them out unless asked for.
"""
from __future__ import annotations

#: the built-in laws: mode name -> "package.module:Class"
LAWS = {
    "off": "mrdrive_core.control.builtin:Off",
    "passive": "mrdrive_core.control.builtin:Passive",
    "semi-active": "mrdrive_core.control.builtin:SemiActive",
    "feedback": "mrdrive_core.control.builtin:Feedback",
    "receding": "mrdrive_core.optimal.receding_mode:Receding",
}

#: the built-in laws with a compiled batch form (``controllers.Controller``,
#: equal to their class bit for bit); the others run their class
COMPILED = ("off", "passive", "semi-active", "feedback")

#: the laws whose decision takes longer than the control period (tens of ms
#: per 5 ms decision, docs/control.md section 9.8): not run unless asked for
SLOW_LAWS = ("receding",)

#: the laws run by default (``compare``, ``mrdrive run``): LAWS but SLOW_LAWS
DEFAULT_LAWS = tuple(m for m in LAWS if m not in SLOW_LAWS)

#: the mode of a plug-in law (its class named by ``law``)
PLUGIN = "plugin"

#: the control modes: the built-in laws, then "plugin"
MODES = (*LAWS, PLUGIN)

#: the paper's modes (off, passive, semi-active): what ``compare``, the
#: fatigue study and the report run by default
PAPER_MODES = ("off", "passive", "semi-active")


def law_spec(mode: str, law: str | None = None) -> str:
    """The ``package.module:Class`` of ``mode`` (``law`` for mode plugin).

    Raises ValueError naming the field for an unknown mode or a missing law."""
    if mode in LAWS:
        return LAWS[mode]
    if mode != PLUGIN:
        raise ValueError(f"mode must be one of {MODES}, not {mode!r}")
    if not law:
        raise ValueError("law: mode plugin needs a law (package.module:Class)")
    return law
