"""``endpoints.short_limbs = "keep"``: a short limb whose distance is below the field around its
base is kept with a raised Dirichlet value, and it is still a leaf (a strict maximum)."""
import pytest

from skelframe.errors import ConfigError
from skelframe.pipeline import Pipeline


def _run(mesh, head, short_limbs):
    return Pipeline({"endpoints": {"name": "auto", "short_limbs": short_limbs},
                     "skinning": {"name": "none"}, "export": {"formats": ["json"]}}).run(mesh, head)


def test_the_stegosaurus_keeps_its_front_feet(load_shared):
    mesh, row = load_shared("q_stegosaurus")
    drop, keep = _run(mesh, row["head"], "drop"), _run(mesh, row["head"], "keep")
    gone = {r["vertex"] for r in drop.endpoints.info["rejected"]}
    assert len(gone) == 2 and drop.endpoints.info["raised"] == []
    raised = {r["vertex"]: r for r in keep.endpoints.info["raised"]}
    assert set(raised) == gone <= set(keep.endpoints.vertices.tolist())
    assert keep.endpoints.info["rejected"] == []
    for r in raised.values():
        assert r["value"] > r["distance"] > 0
    # every endpoint, raised or not, is a leaf of the contour graph: a strict maximum
    assert keep.field.info["endpoints_not_max"] == []
    by_vertex = dict(zip(keep.endpoints.vertices.tolist(), keep.endpoints.values.tolist()))
    assert all(by_vertex[v] == r["value"] for v, r in raised.items())
    assert keep.skeleton.template == "quadruped"


def test_short_limbs_is_drop_or_keep():
    with pytest.raises(ConfigError, match="short_limbs"):
        Pipeline({"endpoints": {"name": "auto", "short_limbs": "yes"}})
