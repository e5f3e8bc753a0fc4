"""A radial body's arms ring their hub; a fan of like branches (feathers) does not."""
from __future__ import annotations

import pytest

from skelframe import Pipeline


def _decision(mesh, head):
    res = Pipeline({"export": {"formats": ["json"]}, "skinning": {"name": "none"}}).run(mesh, head)
    return res.skeleton.template, res.info["template"]["candidates"]["radial"]


@pytest.mark.parametrize("name", ["chill_octopus", "nbogie_octopus", "q_spider"])
def test_the_arms_of_a_radial_creature_ring_their_hub(load_shared, name):
    mesh, row = load_shared(name)
    template, radial = _decision(mesh, row["head"])
    assert radial["rings_its_hub"] is True and template == "radial"


@pytest.mark.parametrize("head", [1913, 1634])
def test_a_birds_fan_of_feathers_is_not_a_radial_body(load_shared, head):
    # clicks on the phoenix's head a few percent from the manifest's: the graph then shows
    # four or six like feathers at one node, all on one side of it
    mesh, _ = load_shared("phoenix_bird")
    template, radial = _decision(mesh, head)
    assert radial["radial_class"] >= 4 and radial["rings_its_hub"] is False
    assert radial["score"] == 0.0 and template != "radial"
