"""`experiments.warm` (what `mrdrive run` calls once before its graphs):
it builds the plant's and the controllers' start-up products of each rig,
and the controllers' only where the rig has dampers.  That those products
are then read from the disk cache: tests/core/test_cache.py."""
from __future__ import annotations

import dataclasses

import pytest

from mrdrive_core.experiments import warm
from mrdrive_core.model.rig import load_rig


@pytest.fixture
def calls(monkeypatch):
    """Plant(...).warm_up() and control_setup(...) recorded, not computed."""
    from mrdrive_core.control import controllers
    from mrdrive_core.plant import plant

    seen = []

    class Plant:
        def __init__(self, rig, model):
            self.rig, self.model = rig, model

        def warm_up(self):
            seen.append(("plant", self.rig.name, self.model))

    monkeypatch.setattr(plant, "Plant", Plant)
    monkeypatch.setattr(controllers, "control_setup",
                        lambda rig: seen.append(("control", rig.name)))
    return seen


def test_warm_builds_the_plant_and_the_controllers(calls):
    rig = load_rig("nominal")
    assert warm.warm(rig, "fem") >= 0.0
    assert calls == [("plant", "nominal", "fem"), ("control", "nominal")]


def test_a_rig_without_dampers_has_no_controller_to_warm(calls):
    rig = dataclasses.replace(load_rig("nominal"), dampers=())
    warm.warm(rig)
    assert calls == [("plant", "nominal", "hybrid")]


def test_cli_warm_warms_every_rig_named(calls, capsys):
    """``python -m mrdrive_cli.warm`` (what ``mrdrive run`` starts) resolves
    the names at the edge and warms each rig."""
    from mrdrive_cli import warm as warm_cli

    assert warm_cli.main(["nominal", "reverse", "--model", "hybrid"]) == 0
    assert [c[1] for c in calls if c[0] == "plant"] == ["nominal", "reverse"]
    err = capsys.readouterr().err.splitlines()
    assert [line.split(" s")[0].rsplit(" ", 1)[0] for line in err] == [
        "warm: nominal (hybrid)", "warm: reverse (hybrid)"]
