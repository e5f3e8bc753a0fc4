"""A head click anywhere on the head is moved to the tip of the head's protrusion (endpoints
``auto``, ``head_to_tip``): one vertex, hence one skeleton, wherever the head is clicked."""
import numpy as np
import pytest

from skelframe.errors import ConfigError
from skelframe.pipeline import Pipeline
from skelframe_plugins.lib.head_finder import head_on_mirror_plane

# the fox's head: on the midline (148), beside it (pairs left and right), and the ear tip (289,
# the highest vertex), from 1 % to 20 % of the fox's size from the snout
HEAD_CLICKS = [148, 162, 127, 174, 115, 169, 120, 194, 95, 289]


def test_every_click_on_the_head_gives_one_vertex(fox):
    used = {head_on_mirror_plane(fox.vertices, fox.faces, fox.edge_graph, v, to_tip=True)[0]
            for v in HEAD_CLICKS}
    assert len(used) == 1
    (u,) = used
    assert abs(fox.vertices[u, 0]) < 1e-6 * fox.scale              # on the midline
    # the tip of the snout: the head's farthest point forward (+z)
    assert fox.vertices[u, 2] > fox.vertices[:, 2].max() - 0.01 * fox.scale


def test_a_click_on_a_foot_stays(fox):
    V = fox.vertices
    foot = int(np.argmin(V[:, 1] - 1e-3 * V[:, 0]))                 # lowest, a little to the left
    u, info = head_on_mirror_plane(V, fox.faces, fox.edge_graph, foot, to_tip=True)
    assert u == foot and info["used"] == foot


def test_the_run_moves_the_click_by_default_and_keeps_the_plane_move_when_asked(fox):
    cfg = {"export": {"formats": ["json"]}, "skinning": {"name": "none"}}
    a = Pipeline(cfg).run(fox, 174)
    b = Pipeline(cfg).run(fox, 148)
    assert a.endpoints.head == b.endpoints.head
    np.testing.assert_array_equal(a.skeleton.joints, b.skeleton.joints)
    assert "tip of the head" in a.endpoints.info["head"]["why"]
    off = Pipeline({**cfg, "endpoints": {"name": "auto", "head_to_tip": False}}).run(fox, 174)
    plane_only, _ = head_on_mirror_plane(fox.vertices, fox.faces, fox.edge_graph, 174)
    assert off.endpoints.head == plane_only != a.endpoints.head


def test_an_ornament_off_the_mirror_plane_is_not_the_heads_tip(load_shared):
    # brainstem's helmet carries a horn curving to one side: its protrusion's tip is the horn's
    mesh, row = load_shared("brainstem")
    cfg = {"export": {"formats": ["json"]}, "skinning": {"name": "none"}}
    on = Pipeline(cfg).run(mesh, row["head"])
    off = Pipeline({**cfg, "endpoints": {"name": "auto", "head_to_tip": False}}).run(mesh, row["head"])
    assert on.endpoints.head == off.endpoints.head, on.endpoints.info["head"]


def test_head_to_tip_must_be_a_boolean():
    with pytest.raises(ConfigError, match="head_to_tip"):
        Pipeline({"endpoints": {"name": "auto", "head_to_tip": "yes"}})
