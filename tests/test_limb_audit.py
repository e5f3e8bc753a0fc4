"""No limb disappears silently: skeleton.json lists every endpoint the final skeleton left out."""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import ALL
from skelframe.artifacts import Endpoints, Skeleton
from skelframe.limb_audit import dropped_limbs
from skelframe.pipeline import Pipeline

# a Y: root (0) -> body (1) -> two arms, each of two joints (2-3 and 4-5)
RAW = Skeleton(np.array([[0, 0, 0], [0, 1, 0], [-1, 2, 0], [-2, 3, 0], [1, 2, 0], [2, 3, 0.0]]),
               [-1, 0, 1, 2, 1, 4])
VERTS = np.array([[-2, 3, 0], [2, 3, 0], [0, 0, 0.0]])     # the two arm tips, the head
EP = Endpoints(2, [0, 1], [1.0, 1.0])


def test_a_limb_the_template_left_out_is_listed_with_the_stage():
    one_arm = Skeleton(np.array([[0, 0, 0], [0, 1, 0], [-1.8, 2.8, 0]]), [-1, 0, 1])
    out = dropped_limbs(RAW, one_arm, EP, VERTS, template="biped")
    assert [(d["vertex"], d["stage"]) for d in out] == [(1, "template biped")] and out[0]["reason"]


def test_a_limb_reached_past_its_middle_is_kept():
    # the leaf need not be at the tip: past the middle of the limb (a hand at the wrist) is enough
    both = Skeleton(np.array([[0, 0, 0], [0, 1, 0], [-1.6, 2.6, 0], [1.6, 2.6, 0]]), [-1, 0, 1, 1])
    assert dropped_limbs(RAW, both, EP, VERTS) == []
    short = Skeleton(np.array([[0, 0, 0], [0, 1, 0], [-1.6, 2.6, 0], [0.4, 1.4, 0]]), [-1, 0, 1, 1])
    assert [d["vertex"] for d in dropped_limbs(RAW, short, EP, VERTS)] == [1]   # not past the middle


def test_endpoints_the_graph_pruned_are_listed_as_the_graphs():
    out = dropped_limbs(RAW, RAW, EP, VERTS, pruned=[1])
    assert out == [{"vertex": 1, "stage": "graph", "reason": out[0]["reason"]}]


@pytest.mark.parametrize("name", ALL)
def test_every_dev_mesh_accounts_for_its_endpoints(load_shared, tmp_path, name):
    mesh, row = load_shared(name)
    pipe = Pipeline({"export": {"formats": ["json"]}})
    res = pipe.run(mesh, row["head"])
    listed = res.info["dropped_endpoints"]
    vertices = {int(v) for v in res.endpoints.vertices}
    assert all(d["vertex"] in vertices and d["stage"] and d["reason"] for d in listed)
    assert {d["vertex"] for d in listed if d["stage"] == "graph"} == set(res.graph.info["pruned_endpoints"])
    # an endpoint that is not listed has a final leaf past the middle of its limb: closer to
    # the tip than to the joint of the embedder's skeleton where that limb branches off
    sk, raw, work = res.skeleton, res.raw_skeleton, res.work_mesh
    kids = np.bincount(raw.parents[raw.parents >= 0], minlength=raw.n_joints)
    leaves = np.vstack([sk.joints[sk.leaves], sk.joints[:1]])
    for v in vertices - {d["vertex"] for d in listed}:
        tip = work.vertices[v]
        j = int(np.argmin(np.linalg.norm(raw.joints - tip, axis=1)))
        while raw.parents[j] >= 0 and kids[raw.parents[j]] == 1:
            j = int(raw.parents[j])
        root = raw.joints[raw.parents[j]] if raw.parents[j] >= 0 else raw.joints[j]
        assert np.any(np.linalg.norm(leaves - tip, axis=1) < np.linalg.norm(leaves - root, axis=1)), v
    pipe.export(res, tmp_path)
    assert json.loads((tmp_path / "skeleton.json").read_text())["dropped_endpoints"] == listed
