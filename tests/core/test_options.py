"""The core's keyword-only options (issue 25 item 3): positional options and
unknown keywords are refused at the entry, naming the option, before
anything is built or run; the core takes loaded Rigs, not names."""
from __future__ import annotations

import pytest

from mrdrive_core.experiments import closed_loop
from mrdrive_core.experiments.identification.unknowns import mr_drum
from mrdrive_core.model.rig import load_rig
from mrdrive_core.plant import plant


@pytest.fixture(scope="module")
def rig():
    return load_rig("nominal")


def test_simulate_refuses_an_unknown_option_naming_it(rig):
    with pytest.raises(TypeError, match=r"simulate: unknown keyword option\(s\) 'modle'"):
        plant.simulate(rig, duration_s=0.01, modle="fem")


def test_simulate_with_a_built_plant_refuses_plant_options(rig):
    """Plant options next to a built plant would be ignored: refused."""
    with pytest.raises(TypeError, match="'supply'"):
        plant.simulate(None, duration_s=0.01, plant=object(), supply=False)


def test_compare_and_run_mode_check_before_running(rig, monkeypatch):
    """The check runs before any run: simulate is never reached."""
    monkeypatch.setattr(plant, "simulate", lambda *a, **k: pytest.fail("ran"))
    with pytest.raises(TypeError, match="compare: unknown keyword option.*'outptu_rate_hz'"):
        closed_loop.compare(rig, modes=("off",), outptu_rate_hz=1000.0)
    with pytest.raises(TypeError, match="run_mode: unknown keyword option.*'bogus'"):
        closed_loop.run_mode(rig, "off", bogus=1)


def test_options_are_keyword_only(rig):
    with pytest.raises(TypeError):
        plant.simulate(rig, 0.01)                       # duration_s positional
    with pytest.raises(TypeError):
        plant.Plant(rig, "fem")                         # model positional
    with pytest.raises(TypeError):
        closed_loop.run_mode(rig, "off", 0.01)
    with pytest.raises(TypeError):
        mr_drum(60.0, 0.07)                             # radius_m positional
    assert mr_drum(60.0, radius_m=0.07).radius_m == 0.07


def test_the_option_sets_are_the_signatures():
    assert {"model", "n_modes", "line", "dampers", "supply"} <= plant.PLANT_OPTIONS
    assert "duration_s" in plant.SIMULATE_OPTIONS and "supply" in plant.SIMULATE_OPTIONS
    assert "model" not in plant.PLANT_ONLY_OPTIONS     # simulate takes it itself


@pytest.mark.parametrize("ref", ["nominal", "src/rig.yaml"])
def test_the_core_takes_a_rig_not_a_name(ref):
    with pytest.raises(TypeError, match="takes a loaded Rig"):
        plant.Plant(ref)
