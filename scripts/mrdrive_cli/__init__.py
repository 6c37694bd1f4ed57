"""`scripts/mrdrive <subcommand>`: the project's one user entry point.

Every module ``cmd_<name>.py`` in this package is a subcommand.  It defines
``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
Analysis subcommands print a readable table by default and exactly one JSON
object with ``--json``.
"""
