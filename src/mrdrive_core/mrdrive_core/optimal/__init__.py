"""Stage optimal: the best command of a run, and the law that plans it online.

``limit`` (the offline limit: the open-loop k(t) problem of the paper's
measure, its adjoint-based L-BFGS-B optimiser, the time-domain best
constant, the parallel starts and their disk cache) and ``receding`` (the
receding-horizon law: the same problem over a moving horizon from the
state a rig can know), ``horizon_fast`` (its faster decision) and
``receding_mode`` (mode ``receding`` of ``control.registry``: the law with
its decision by name).  Between
``plant``/``control``/``analysis`` (which it uses: the plant's kernel and
adjoint are its model) and ``experiments`` (the studies, figures and
commands that use it); never imports ``experiments``.
"""
