"""Control laws as plug-ins (issue 23 item 1; docs/control.md, "Bring your own law"):
the loader, the guard of a failing law, the built-in laws through the protocol
against the batch Controller (bit for bit), the worked example, one MODES."""
from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import numpy as np
import pytest

from mrdrive_core.control import controllers, plugin, registry
from mrdrive_core.model.rig import load_rig

ROOT = Path(__file__).resolve().parents[2]
SKYHOOK = "mrdrive_core.examples.skyhook:ClippedSkyhook"


@pytest.fixture(scope="module")
def rig():
    return load_rig("nominal")


@pytest.fixture(scope="module")
def setup(rig):
    return controllers.control_setup(rig)


@pytest.fixture(scope="module")
def context(rig, setup):
    return controllers.law_context(rig, setup)


def _measured(t=0.0, names=("motor", "damper_1", "damper_2", "tool"), speeds=(1.0,) * 4,
              rings=(0.0, 0.0)):
    return plugin.Measured(t, tuple(names), np.array(speeds, float), np.array(rings, float))


# -- one registry, MODES once -------------------------------------------------------
def test_modes_are_the_registry_and_defined_once():
    assert registry.MODES == (*registry.LAWS, "plugin")
    assert controllers.MODES is registry.MODES
    # no other module of the project spells out a list of three or more mode names
    names = set(registry.MODES)
    found = []
    for f in [*(ROOT / "src").rglob("*.py"), *(ROOT / "scripts").rglob("*.py")]:
        if f.name == "registry.py" or "__pycache__" in f.parts:
            continue
        for node in ast.walk(ast.parse(f.read_text(), filename=str(f))):
            if isinstance(node, (ast.Tuple, ast.List)):
                words = [e.value for e in node.elts if isinstance(e, ast.Constant)]
                if len(words) >= 3 and len(words) == len(node.elts) and set(words) <= names:
                    found.append(f"{f.relative_to(ROOT)}:{node.lineno} {words}")
    assert not found, found


def test_every_built_in_law_loads_through_the_plug_in_loader(context):
    for mode, spec in registry.LAWS.items():
        law = plugin.start_law(spec, context)
        assert plugin.wants(law) in ("state", "spectra"), mode
        assert isinstance(law, plugin.Law), mode


# -- the loader: errors name the field ---------------------------------------------
@pytest.mark.parametrize("spec,params,needle", [
    ("no_colon", None, "law: 'no_colon' is not package.module:Class"),
    ("a:b:c", None, "law: 'a:b:c' is not package.module:Class"),
    ("no_such_module_xyz:Law", None, "law: cannot import 'no_such_module_xyz'"),
    ("mrdrive_core.examples.skyhook:Nope", None, "law: module 'mrdrive_core.examples.skyhook' has no 'Nope'"),
    (SKYHOOK, "{bogus: 1}", "law_params: mrdrive_core.examples.skyhook:ClippedSkyhook does not take ['bogus']"),
    (SKYHOOK, "[1, 2]", "law_params: must be a mapping"),
    (SKYHOOK, "{c: [", "law_params: not JSON/YAML"),
])
def test_bad_laws_are_refused_naming_the_field(context, spec, params, needle):
    with pytest.raises(ValueError) as exc:
        plugin.start_law(spec, context, params)
    assert str(exc.value).startswith(needle), str(exc.value)
    assert "\n" not in str(exc.value)


def test_law_params_reach_the_class(context):
    law = plugin.start_law(SKYHOOK, context, '{"c": 3.5, "tau_s": 0.05}')
    assert (law.c, law.tau_s) == (3.5, 0.05)
    assert plugin.start_law(SKYHOOK, context, {"c": 1.5}).c == 1.5
    assert plugin.parse_law_params("") == {} and plugin.parse_law_params("{c: 2}") == {"c": 2}


# -- the guard ---------------------------------------------------------------------
class _Clock:
    """A clock the test advances: ``step`` s per reading when ``slow``."""

    def __init__(self):
        self.t, self.slow = 0.0, False

    def __call__(self):
        self.t += 0.5 if self.slow else 0.0
        return self.t


def _runner(context, script, max_failures=3, budget_s=None, clock=None):
    from tests.laws import Scripted

    law = Scripted(script)
    law.start(context)
    lines = []
    r = plugin.LawRunner(law, context, max_failures=max_failures, budget_s=budget_s,
                         log=lines.append, clock=clock or _Clock(), name="law test")
    return r, law, lines


@pytest.mark.parametrize("what,cause", [("raise", "raised"), ("nan", "non-finite"),
                                        ("short", "wrong length"), ("text", "not numbers")])
def test_a_failing_call_keeps_the_last_valid_command(context, what, cause):
    r, law, lines = _runner(context, ("ok", what, what, "ok"), max_failures=5)
    k0 = r(None)
    assert np.array_equal(k0, [1.0, 1.0])                      # call 0: base
    for _ in range(2):
        k = r(None)
        assert np.array_equal(k, k0)                           # the last valid one
    assert r.counts[cause] == 2 and r.failures == 2 and r.in_row == 2
    assert sum(r.counts.values()) == 2
    assert np.array_equal(r(None), [1.03, 1.03])               # call 3 answers again
    assert r.in_row == 0
    assert len(lines) == 1                                     # logged once
    assert "keeping the last valid command" in lines[0]


def test_before_any_valid_command_the_fallback_is_the_passive_optimum(context, setup):
    r, _, _ = _runner(context, ("raise",), max_failures=100)
    assert np.array_equal(r(None), setup.passive.k)


def test_a_call_over_budget_is_a_failure(context):
    clock = _Clock()
    r, law, lines = _runner(context, ("ok",), budget_s=1e-3, clock=clock)
    k0 = r(None)
    clock.slow = True                      # every call now takes 0.5 s on this clock
    assert np.array_equal(r(None), k0) and r.counts["overran"] == 1
    assert "took 500 ms, more than the budget of 1 ms" in lines[0]
    clock.slow = False
    assert np.array_equal(r(None), [1.02, 1.02])


def test_after_n_failures_in_a_row_passive_until_the_law_answers(context, setup):
    r, law, lines = _runner(context, ("ok", "raise", "raise", "raise", "raise", "ok"),
                            max_failures=3)
    k0 = r(None)
    assert np.array_equal(r(None), k0) and np.array_equal(r(None), k0)   # failures 1, 2
    assert np.array_equal(r(None), setup.passive.k)                       # 3rd: passive
    assert np.array_equal(r(None), setup.passive.k) and r.fallbacks == 1
    assert np.array_equal(r(None), [1.05, 1.05])                          # answers again
    assert r.counts["raised"] == 4 and r.in_row == 0
    assert len([t for t in lines if "commanding the passive" in t]) == 1
    assert any("answering again" in t for t in lines)
    assert len([t for t in lines if "failed:" in t]) == 1                 # once per cause


def test_valid_answers_are_clipped_to_the_device_range(context):
    class Wild:
        wants = "state"

        def command(self, m):
            return [-5.0, 1e9]

    r = plugin.LawRunner(Wild(), context)
    assert np.array_equal(r(None), [context.k_min[0], context.k_max[1]])
    assert r.failures == 0


def test_reset_and_close_reach_the_law(context):
    r, law, _ = _runner(context, ("ok", "ok"))
    r.reset()                   # as new (started, nothing answered): not passed on
    assert law.resets == 0
    r(None)
    r.reset()
    r.reset()                   # nothing answered since the last one
    assert (law.resets, r.resets) == (1, 1)
    r(None)
    r.reset()
    r.close()
    assert (law.resets, law.closed) == (2, 1)


# -- the built-in laws through the protocol = the batch Controller, bit for bit --------
def _protocol_controller(rig, setup, mode, command_every=1):
    ctx = controllers.law_context(rig, setup)
    law = plugin.start_law(registry.LAWS[mode], ctx)
    runner = plugin.LawRunner(law, ctx, trusted=True)
    return plugin.LawController(runner, estimator=setup.estimator, command_every=command_every)


@pytest.mark.parametrize("mode,every", [("passive", 1), ("semi-active", 1),
                                        ("semi-active", 3), ("feedback", 1)])
def test_built_in_laws_through_the_protocol_equal_the_controller(rig, setup, mode, every):
    from mrdrive_core.plant import plant

    duration = 0.15
    ref = controllers.make_controller(rig, mode, setup=setup, command_every=every)
    res = plant.simulate(rig, duration_s=duration, controller=ref, output_rate_hz=1000.0)
    via = _protocol_controller(rig, setup, mode, command_every=every)
    res2 = plant.simulate(rig, duration_s=duration, controller=via, output_rate_hz=1000.0)
    assert np.array_equal(res.data, res2.data)
    if mode != "passive":
        k_ref = np.array([k for _, k, _ in ref.log])
        k_via = np.array([k for _, k, _ in via.log])
        assert len(k_via) == len(k_ref) > 0
        assert np.array_equal(k_via, k_ref)


def test_message_lines_are_what_the_controller_reads(setup):
    """The batch spectra path gives a law the lines of the ExcitationSpectrum
    the estimator node would publish (its message built the same way)."""
    from mrdrive_core.control import estimator as est

    cfg = est.with_sensor_rows(setup.estimator, ("motor", "tool"))
    st, spec = est.update(cfg, est.EstimatorState(), 0.1, [150.0, 140.0])
    le, lr = plugin.message_lines(spec)
    n_e, n_r = len(spec.lines_e), len(spec.lines_r)
    assert le.shape == lr.shape == (n_e + n_r, 2)
    assert np.array_equal(le[:n_e], np.abs(spec.lines_e)) and not le[n_e:, 1].any()
    assert np.array_equal(lr[n_e:], np.abs(spec.lines_r)) and not lr[:n_e, 1].any()


# -- the worked example ------------------------------------------------------------
def test_clipped_skyhook_follows_its_closed_form(context):
    """k = clip(c v / (w_h - w_r), k_min, k_max) where v (w_h - w_r) > 0,
    else k_min; v = w_h minus its first-order low-pass."""
    from mrdrive_core.examples.skyhook import ClippedSkyhook

    law = ClippedSkyhook(c=2.0, tau_s=0.02)
    law.start(context)
    kmin, kmax = context.k_min, context.k_max
    names = ("motor", "damper_1", "damper_2", "tool")
    k = law.command(_measured(0.0, names, (10.0, 100.0, 100.0, 9.0)))
    assert np.array_equal(k, kmin)                     # v = 0 on the first state
    # dt = tau/2: the low-pass moves half way, v = (w_new - w_old) / 2
    w = np.array([100.4, 99.0])                        # damper_1 speeds up, damper_2 down
    rings = np.array([100.0, 98.5])
    k = law.command(_measured(0.01, names, (10.0, *w, 9.0), rings))
    v = (w - 100.0) / 2
    expect = np.clip(np.where(v * (w - rings) > 0, 2.0 * v / (w - rings), kmin), kmin, kmax)
    np.testing.assert_allclose(k, expect, rtol=1e-12)
    assert k[0] == pytest.approx(2.0 * 0.2 / 0.4) and k[1] == kmin[1]
    # a relative speed of the sign of v but tiny: clipped at k_max
    k = law.command(_measured(0.02, names, (10.0, 101.0, 99.0, 9.0), (100.9999, 98.5)))
    assert k[0] == kmax[0]


def test_the_docs_show_the_example_module():
    text = (ROOT / "docs" / "control.md").read_text()
    src = (ROOT / "src" / "mrdrive_core" / "mrdrive_core" / "examples" / "skyhook.py").read_text()
    body = src[src.index("import numpy as np"):].rstrip()
    assert body in text, "docs/control.md must show examples/skyhook.py from its imports on"
    assert len(body.splitlines()) <= 40
    assert f"--law {SKYHOOK}" in text


@pytest.mark.slow
def test_compare_with_a_plug_in_law_keeps_the_schema(main_cli):
    rc, out, err = main_cli("compare", "--rig", "nominal", "--duration", "0.2", "--no-limit",
                            "--no-receding", "--law", SKYHOOK, "--law-params", '{"c": 2.0}',
                            "--json")
    assert rc == 0, err
    data = json.loads(out)
    assert list(data["modes"]) == [*registry.DEFAULT_LAWS, "plugin"] and data["law"] == SKYHOOK
    keys = {m: set(s) for m, s in data["modes"].items()}
    assert all(k == keys["off"] for k in keys.values())
    assert np.isfinite(data["modes"]["plugin"]["dynamic_percent_of_off"])
    # the scoreboard: every mode again at the 8 load phases, none a tuning phase
    ph = data["load_phases"]
    assert set(ph["modes"]) == set(data["modes"]) and len(ph["phases_rad"]) == 8
    assert not set(ph["phases_rad"]) & set(ph["tuning_phases_rad"]) and 0.0 not in ph["phases_rad"]
    for m, s in ph["modes"].items():
        assert len(s["percent"]) == 8 and s["min"] <= s["mean"] <= s["max"], m
        assert s["min"] == min(s["percent"]) and s["max"] == max(s["percent"]), m
    assert ph["modes"]["off"]["percent"] == pytest.approx([100.0] * 8)
    # another load phase is another run: passive moves (the spread is not phase 0 copied)
    assert max(ph["modes"]["passive"]["percent"]) - min(ph["modes"]["passive"]["percent"]) > 0.01


@pytest.mark.slow
def test_compare_runs_mode_receding_with_its_law_params(main_cli):
    """compare runs mode receding by default; --law-params without --law
    reach its law (decision, horizon), and the JSON says which it ran."""
    rc, out, err = main_cli("compare", "--rig", "nominal", "--duration", "0.05", "--no-limit",
                            "--no-phases", "--law-params",
                            '{"decision": "full", "horizon": 2, "max_iter": 1}', "--json")
    assert rc == 0, err
    data = json.loads(out)
    assert list(data["modes"]) == [*registry.DEFAULT_LAWS, "receding"]
    assert data["receding"]["decision"] == "full" and data["receding"]["horizon"] == 2
    assert np.isfinite(data["modes"]["receding"]["dynamic_percent_of_off"])


@pytest.mark.parametrize("args,needle", [
    (["--law-params", "{decision: warp-drive}"], "mrdrive compare: --law-params.decision: "),
    (["--law-params", "{c: 1}", "--no-receding"],
     "mrdrive compare: --law-params: given without --law and with --no-receding"),
    (["--law", "no_such_module_xyz:Law"], "mrdrive compare: --law: cannot import"),
    (["--law", SKYHOOK, "--law-params", "{bogus: 1}"], "mrdrive compare: --law-params: "),
    (["--law-params", "{c: 1}"], "mrdrive compare: --law-params: mode receding does not take"),
])
def test_compare_refuses_a_bad_law_in_one_line(main_cli, args, needle):
    rc, out, err = main_cli("compare", "--rig", "nominal", "--no-limit", *args)
    lines = err.strip().splitlines()
    assert rc == 2 and "Traceback" not in err
    assert re.match(re.escape(needle), lines[-1]), lines


@pytest.fixture
def main_cli(capsys):
    from mrdrive_cli.__main__ import main

    def run(*args):
        capsys.readouterr()
        try:
            rc = main([str(a) for a in args])
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else 1
        out, err = capsys.readouterr()
        return rc, out, err
    return run
