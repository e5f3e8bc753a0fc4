"""Touching parts: knees that meet make a loop, which is unglued so each leg stays whole."""
import numpy as np

from _meshes import knock_kneed
from skelframe.artifacts import Mesh
from skelframe.pipeline import Pipeline
from skelframe.topology import mesh_report


def test_touching_knees_are_unglued_and_each_leg_keeps_its_side():
    v, f, head = knock_kneed()
    mesh = Mesh(v, f)
    assert mesh_report(mesh)["genus"] == 1            # the gap between the thighs
    res = Pipeline({"template": {"name": "none"}, "export": {"formats": ["json"]}}).run(mesh, head)
    assert res.graph.info["critical_points"]["before"]["loops"] == 1
    sk = res.raw_skeleton
    assert [c["parts"] for c in sk.info["contacts_unglued"]] == [2]
    feet = [i for i in sk.leaves if sk.joints[i][2] < -1.5]
    assert len(feet) == 2
    for leaf in feet:
        side = np.sign(sk.joints[leaf][0])
        chain, j = [], sk.parents[leaf]
        while j >= 0 and sk.labels[j] != "axis":
            chain.append(j)
            j = sk.parents[j]
        # every joint between the foot and the pelvis is on the foot's side: the leg was not
        # rerouted through the other knee, and reaches up to the hip (z > -0.5)
        assert chain and all(np.sign(sk.joints[k][0]) == side for k in chain)
        assert max(sk.joints[k][2] for k in chain) > -0.5


def test_shared_contour_centres_change_nothing_and_are_reused(load_shared):
    # brainstem's repaired proxy has many loops: the σ search unglues 150+ graph variants
    from skelframe_plugins.lib import contacts

    mesh, row = load_shared("brainstem")
    res = Pipeline({"template": {"name": "none"}, "export": {"formats": ["json"]}}).run(mesh, row["head"])
    work, values = res.work_mesh, res.field.values
    from skelframe_plugins.graph.reeb import find_head_node
    from skelframe_plugins.lib.reeb_graph import reeb_graph

    G = reeb_graph(work.faces, values, res.field.rank)
    head = find_head_node(G, work, res.endpoints.head)
    plain, shared = G.copy(), G.copy()
    cache: dict = {}
    a = contacts.unglue_contacts(plain, work, values, protected={head})
    b = contacts.unglue_contacts(shared, work, values, protected={head}, centres=cache)
    assert a == b and len(cache) > 0
    assert sorted(plain.edges(keys=True)) == sorted(shared.edges(keys=True))
    n = len(cache)
    calls = []
    real = contacts.contour_centre
    contacts.contour_centre = lambda *args: calls.append(1) or real(*args)
    try:
        contacts.unglue_contacts(G.copy(), work, values, protected={head}, centres=cache)
    finally:
        contacts.contour_centre = real
    assert not calls and len(cache) == n       # a copy of the same graph: every centre reused
