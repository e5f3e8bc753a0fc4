"""A head click beside the face's midline is moved onto the mirror plane (endpoints ``auto``,
``head_on_plane``): the same skeleton wherever the head is clicked."""
import numpy as np
import pytest

from skelframe.errors import ConfigError
from skelframe.pipeline import Pipeline
from skelframe_plugins.lib.head_finder import head_on_mirror_plane

# the fox is modelled mirror-symmetric about x = 0: its midline vertices have x = 0 exactly
BESIDE = [162, 127, 174, 115, 169, 120, 194, 95]      # clicks on the head, |x| from 1.5 to 4.9


def test_clicks_beside_the_midline_land_on_it_and_mirror_clicks_land_alike(fox):
    V = fox.vertices
    used = {}
    for v in BESIDE:
        u, info = head_on_mirror_plane(V, fox.faces, fox.edge_graph, v)
        assert abs(V[u, 0]) < 1e-6 * fox.scale, (v, info)
        assert info["given"] == v and info["used"] == u and info["why"] == "moved onto the mirror plane"
        assert 0 < info["moved"] < 0.05
        used[v] = u
    for a, b in zip(BESIDE[0::2], BESIDE[1::2]):      # left and right of the face: one vertex
        assert used[a] == used[b]


def test_a_click_on_the_midline_stays(fox):
    u, info = head_on_mirror_plane(fox.vertices, fox.faces, fox.edge_graph, 148)
    assert u == 148 and info["moved"] == 0.0 and info["why"] == "on the mirror plane"


def test_a_click_far_from_the_plane_is_not_a_head_and_stays(fox):
    v = int(np.argmax(fox.vertices[:, 0]))            # the outermost vertex: a foot or an ear
    u, info = head_on_mirror_plane(fox.vertices, fox.faces, fox.edge_graph, v)
    assert u == v and "farther from the mirror plane" in info["why"]


def test_the_run_records_and_uses_the_moved_head(fox):
    res = Pipeline({"endpoints": {"name": "auto", "head_to_tip": False},
                    "export": {"formats": ["json"]}, "skinning": {"name": "none"}}).run(fox, 174)
    rec = res.endpoints.info["head"]
    assert rec["given"] == 174 and rec["used"] == res.endpoints.head == 145
    ref = Pipeline({"endpoints": {"name": "auto", "head_to_tip": False},
                    "export": {"formats": ["json"]}, "skinning": {"name": "none"}}).run(fox, 145)
    assert res.skeleton.names == ref.skeleton.names
    np.testing.assert_array_equal(res.skeleton.joints, ref.skeleton.joints)


def test_the_click_is_kept_when_asked(fox):
    res = Pipeline({"endpoints": {"name": "auto", "head_on_plane": False},
                    "export": {"formats": ["json"]}, "skinning": {"name": "none"}}).run(fox, 174)
    assert res.endpoints.head == 174 and "head" not in res.endpoints.info


def test_head_on_plane_must_be_a_boolean():
    with pytest.raises(ConfigError, match="head_on_plane"):
        Pipeline({"endpoints": {"name": "auto", "head_on_plane": "yes"}})
