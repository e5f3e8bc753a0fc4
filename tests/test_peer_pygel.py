"""benchmarks/peer_pygel.py: PyGEL3D's curve skeleton turned into a skelframe Skeleton.

The conversion is tested on a small graph of its own (no PyGEL3D needed) and on the fox,
which ships in the repository (skipped with the reason when PyGEL3D, the ``peers`` extra,
is not importable).
"""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from conftest import EXAMPLE_MESH, ROOT

FOX_HEAD = 148     # MANIFEST.md


def _peer():
    spec = importlib.util.spec_from_file_location("peer_pygel", ROOT / "benchmarks" / "peer_pygel.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


peer = _peer()
needs_pygel = pytest.mark.skipif(peer.unavailable() is not None, reason=str(peer.unavailable()))


def _assert_tree(sk, n):
    p = np.asarray(sk.parents)
    assert sk.n_joints == n
    assert p[0] == -1 and np.count_nonzero(p < 0) == 1            # one root, joint 0
    assert np.all(p[1:] < np.arange(1, n)) and np.all(p[1:] >= 0)  # parents before children
    assert len(sk.bones) == n - 1


def test_cycle_cut_and_parts_bridged():
    # a square (one cycle) with a tail, and a separate segment beside it
    pos = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 2, 0],
                    [3, 0, 0], [4, 0, 0]], dtype=float)
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [3, 4], [5, 6], [6, 5], [2, 2]])
    sk, info = peer.graph_to_skeleton(pos, edges, root_point=[0, 2.1, 0])
    _assert_tree(sk, 7)
    assert info["root"] == 4 and np.allclose(sk.joints[0], pos[4])
    assert info["edges"] == 6                     # the duplicate and the loop are ignored
    assert (info["components"], info["cycles"], info["bridges"]) == (2, 1, 1)
    assert info["bridge_length"] == pytest.approx(2.0)   # node 1 (1, 0) to node 5 (3, 0)
    # every position of the graph is a joint, none moved
    assert sorted(map(tuple, sk.joints)) == sorted(map(tuple, pos))


@needs_pygel
def test_fox_curve_skeleton_is_a_deterministic_tree():
    from skelframe.meshio import load_mesh

    if not EXAMPLE_MESH.exists():
        pytest.skip(f"{EXAMPLE_MESH} is missing (skelframe installed without its examples/; "
                    f"run the tests from a clone)")
    mesh = load_mesh(EXAMPLE_MESH)
    head = mesh.vertices[FOX_HEAD]
    pos, edges, info = peer.curve_skeleton(mesh.vertices, mesh.faces, "pygel3d")
    assert info["closed"] and info["valid"]
    sk, conv = peer.graph_to_skeleton(pos, edges, head)
    _assert_tree(sk, len(pos))
    assert conv["components"] == 1 and conv["bridges"] == 0
    # the root is the skeleton node nearest the head vertex
    assert np.allclose(sk.joints[0], pos[np.argmin(np.linalg.norm(pos - head, axis=1))])
    pos2, edges2, _ = peer.curve_skeleton(mesh.vertices, mesh.faces, "pygel3d")
    sk2, conv2 = peer.graph_to_skeleton(pos2, edges2, head)
    assert np.array_equal(pos, pos2) and np.array_equal(edges, edges2)
    assert np.array_equal(sk.joints, sk2.joints) and np.array_equal(sk.parents, sk2.parents)
    assert conv == conv2
