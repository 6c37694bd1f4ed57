"""Baseline policies of ``mrdrive/Rig-v0`` and their table (docs/gym.md).

A policy is ``callable(obs) -> action``, made fresh per episode by
``make_policy`` (the core's laws keep state).  The laws see the env's
``sample()``: the batch controller's Sample at the control instant, so with
``action_every=1`` an episode of a law is its ``compare`` run.

* ``random``: k uniform in the device range (the action space's sampler,
  seeded per episode);
* ``k_min``: the smallest k the device has.  "off" (k = 0 exactly, the
  rings decoupled) is not an action: it is the reference, 100 % and a
  return of -100 by definition;
* ``passive``: eq. 10's constant optimum;
* ``semi-active``: eq. 9 (``control.controllers``, mode "semi-active");
* ``feedback``: the state feedback (``control.feedback``);
* ``limit``: the offline limit's open-loop schedule (``optimal.limit``)
  replayed as actions, when it is in the disk cache (``scripts/mrdrive
  compare --limit`` or ``scripts/mrdrive limit`` computes it, minutes);
  otherwise its row says so.
"""
from __future__ import annotations

import time

import numpy as np

from ..analysis.measures import WINDOW_S
from .rig import NOMINAL_DRAW

#: the baselines, in the table's order
BASELINES = ("random", "k_min", "passive", "semi-active", "feedback", "limit")
#: the core's control modes behind the law baselines
LAW_MODES = {"semi-active": "semi-active", "feedback": "feedback"}


def make_policy(name: str, env, *, setup=None, limit=None, seed: int = 0):
    """A fresh ``policy(obs) -> action`` of baseline ``name`` for ``env``
    (a RigEnv, possibly wrapped).  ``setup``: the rig's ControlSetup
    (built when needed and not given); ``limit``: a LimitResult (needed for
    "limit")."""
    u = env.unwrapped
    if name == "random":
        space = env.action_space
        space.seed(seed)
        return lambda obs: space.sample()
    if name == "k_min":
        k = u.k_min.copy()
        return lambda obs: k
    if name not in BASELINES:
        raise ValueError(f"baseline: one of {', '.join(BASELINES)}, not {name!r}")
    if name == "limit":
        if limit is None:
            raise ValueError("baseline limit: no limit schedule given (not in the cache)")
        from ..optimal.limit import Schedule

        law = Schedule(limit.times, limit.k)
        return lambda obs: law(u.sample())
    from ..control.controllers import control_setup, make_controller

    setup = setup or control_setup(u.rig)
    if name == "passive":
        k = np.asarray(setup.passive.k, dtype=np.float64).copy()
        return lambda obs: k
    law = make_controller(u.rig, LAW_MODES[name], setup=setup)
    return lambda obs: law(u.sample())


def run_episode(env, policy, *, seed=None, options=None) -> dict:
    """One episode; returns {"return", "dynamic_percent_of_off" (the last
    step's info), "steps", "draw" (reset's info), "wall_s"}."""
    t0 = time.perf_counter()
    obs, draw = env.reset(seed=seed, options=options)
    total, steps, done, info = 0.0, 0, False, {}
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += float(reward)
        steps += 1
        done = terminated or truncated
    return {"return": total, "dynamic_percent_of_off": info.get("dynamic_percent_of_off"),
            "steps": steps, "draw": draw, "wall_s": time.perf_counter() - t0}


def table(env, *, seeds=range(4), baselines=BASELINES, limit="cached", setup=None) -> dict:
    """The baseline table of ``env`` (made with ``load_phase="random"``).

    Per baseline: the episode of ``NOMINAL_DRAW`` (load phase 0, no
    variation: ``compare``'s run; return and dynamic RMS % of off) and the
    mean of the return over
    ``seeds`` (``reset(seed=s)``: drawn phases, and the variations the env
    was made with).  ``limit``: "cached" (the limit row only if its
    schedule is in the disk cache), a LimitResult, or None (no limit row).
    Returns {"rig", "episode_s", "seeds", "rows": [{baseline, return_phase0,
    dynamic_percent_of_off_phase0, returns, mean_return, note}]}.
    """
    u = env.unwrapped
    from ..control.controllers import control_setup

    setup = setup or control_setup(u.rig)
    note_limit = None
    if limit == "cached":
        from ..experiments.limit_runs import cached_limit

        limit = cached_limit(u.rig)
        if limit is None:
            note_limit = ("not in the cache: `scripts/mrdrive gym-baselines --limit` or "
                          f"`scripts/mrdrive limit --rig {u.rig.name}` computes it (minutes)")
    rows = []
    for name in baselines:
        row = {"baseline": name, "return_phase0": None, "dynamic_percent_of_off_phase0": None,
               "returns": [], "mean_return": None, "note": None}
        if name == "limit" and limit is None:
            row["note"] = note_limit or "no limit asked for"
            rows.append(row)
            continue
        if name == "limit":
            row["note"] = (f"schedule of {len(limit.times)} intervals of "
                           f"{1e3 * limit.interval_s:g} ms, optimised at phase 0")
        policy = make_policy(name, env, setup=setup, limit=limit, seed=0)
        ep = run_episode(env, policy, seed=0, options=NOMINAL_DRAW)
        row["return_phase0"] = ep["return"]
        row["dynamic_percent_of_off_phase0"] = ep["dynamic_percent_of_off"]
        for s in seeds:
            policy = make_policy(name, env, setup=setup, limit=limit, seed=int(s) + 1)
            row["returns"].append(run_episode(env, policy, seed=int(s))["return"])
        if row["returns"]:
            row["mean_return"] = float(np.mean(row["returns"]))
        rows.append(row)
    return {"rig": u.rig.name, "episode_s": WINDOW_S, "seeds": [int(s) for s in seeds],
            "variations": u.variations is not None, "rows": rows,
            "off": {"return": -100.0, "dynamic_percent_of_off": 100.0,
                    "note": "k = 0 exactly: the reference of every episode, not an action"}}

