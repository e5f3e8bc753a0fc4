"""The paper's pipeline on every closed dev mesh: leaves are exactly the endpoints."""
import numpy as np
import pytest

from conftest import ALL, CLOSED
from skelframe.pipeline import Pipeline


@pytest.mark.parametrize("name", CLOSED or ["fox"])
def test_leaves_are_exactly_the_endpoints(load_shared, name):
    mesh, row = load_shared(name)
    res = Pipeline({"template": {"name": "none"}, "export": {"formats": ["json"]}}).run(mesh, row["head"])
    sk, ep = res.skeleton, res.endpoints
    assert len(ep.vertices) >= 2
    # the endpoints are vertices of the mesh the skeleton was computed on: the dev mesh, or
    # the proxy the automatic repair made of a mesh of several parts
    work = res.work_mesh
    if mesh.components[0] > 1:
        assert work is not mesh
    # each leaf stands for one endpoint (its node's vertex); it sits at the centre of that
    # limb's end cap, a limb's radius in from the vertex (tests/test_extremity_joints.py); a round
    # head is all cap, its base at the neck: 13 % of the size on chill_octopus, 26 % on spot
    roles = sk.info["roles"]
    ends = list(sk.leaves)
    if sk.parents[0] == -1 and sk.labels[0] == "head":
        ends.append(0)                    # rooted at the head: the head is the root, not a leaf
    want = {int(v) for v in ep.all_vertices}
    got = [roles[i]["vertex"] for i in ends]
    assert sorted(got) == sorted(want)
    for i, v in zip(ends, got):
        assert np.linalg.norm(sk.joints[i] - work.vertices[v]) < 0.3 * work.scale
    info = res.graph.info["critical_points"]
    # the harmonic field has no extremum but the constrained vertices
    assert info["before"]["min"] + info["before"]["max"] == len(ep.all_vertices)
    assert res.graph.info["pruned_endpoints"] == []


@pytest.mark.parametrize("name", ALL or ["fox"])
def test_every_dev_mesh_gets_a_skeleton(load_shared, name):
    mesh, row = load_shared(name)
    res = Pipeline({"export": {"formats": ["json"]}}).run(mesh, row["head"])
    assert res.skeleton.n_joints >= 10
    assert np.all(np.isfinite(res.skeleton.joints))
    # joints lie within the mesh's bounding box, grown by a few percent
    lo, hi = mesh.bbox
    pad = 0.05 * mesh.scale
    assert np.all(res.skeleton.joints >= lo - pad) and np.all(res.skeleton.joints <= hi + pad)
