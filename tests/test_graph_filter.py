"""Filtering (paper section 2.3) and the symmetry axis (section 3.2) on hand-made graphs."""
import networkx as nx
import numpy as np
import pytest

from skelframe.artifacts import Mesh
from skelframe_plugins.lib.graph_filter import (auto_threshold, contract_interior, multiresolution, prune_leaves,
                                           splice_node)
from skelframe_plugins.lib.symmetry import branch_signature, symmetry_axis


def graph(nodes: dict, arcs: list) -> nx.MultiGraph:
    """nodes: id -> f; arcs: (u, v) pairs, oriented from lower to higher f."""
    G = nx.MultiGraph()
    for u, f in nodes.items():
        G.add_node(u, f=float(f), vertex=u, members=[u], kind="saddle")
    for u, v in arcs:
        lo, hi = (u, v) if nodes[u] <= nodes[v] else (v, u)
        G.add_edge(u, v, lo=lo, hi=hi, f_lo=float(nodes[lo]), f_hi=float(nodes[hi]),
                   tris=np.zeros(0, dtype=np.int64), span=np.zeros((0, 2)))
    return G


def figure4():
    """Figure 4's situation: a saddle S with a leaf a below it and two short leaves b, c above
    (Z, unconnected, only fixes the value range to 1). Weights: S-a 0.17, S-b 0.05, S-c 0.055."""
    a, S, b, c, Z = range(5)
    G = graph({a: 0.0, S: 0.17, b: 0.22, c: 0.225, Z: 1.0}, [(a, S), (S, b), (S, c)])
    return G, (a, S, b, c)


def test_figure_4_pruning_in_increasing_order_keeps_an_arc():
    """β = 0.18: pruned lightest first, b goes, S is spliced and a-c (0.225) stays."""
    G, (a, S, b, c) = figure4()
    history = []
    removed = prune_leaves(G, 0.18, history)
    assert removed == [b]
    assert G.number_of_edges() == 1 and G.has_edge(a, c)
    weights = [h["weight"] for h in history if h["op"] == "prune"]
    assert weights == sorted(weights)


def test_figure_4_without_order_the_graph_reduces_to_one_node():
    """The paper's counter-example: removing a first (0.17 < β) splices b-S-c into one light
    arc, which goes too."""
    G, (a, S, b, c) = figure4()
    G.remove_node(a)                       # not the lightest: what an unsorted pass may do
    assert splice_node(G, S) is not None
    prune_leaves(G, 0.18, [])
    assert G.number_of_edges() == 0


def test_sigma_contracts_the_saddles_of_one_symmetric_branching():
    """Two arms that split off at slightly different levels become one branching node."""
    head, s1, s2, arm_l, arm_r, feet = range(6)
    nodes = {head: 0.0, s1: 0.30, s2: 0.31, arm_l: 0.6, arm_r: 0.62, feet: 1.0}
    G = graph(nodes, [(head, s1), (s1, arm_l), (s1, s2), (s2, arm_r), (s2, feet)])
    history = []
    n = contract_interior(G, 0.05, history, protected={head})
    assert n == 1 and G.number_of_nodes() == 5
    merged = [u for u in G if G.degree(u) == 4]
    assert len(merged) == 1 and set(G.nodes[merged[0]]["members"]) == {s1, s2}
    assert history[0]["op"] == "contract"


def test_auto_threshold_finds_the_gap():
    assert auto_threshold([0.001, 0.0012, 0.2, 0.3], cap=0.1) == pytest.approx(np.sqrt(0.0012 * 0.2))
    assert auto_threshold([0.2, 0.3, 0.25], cap=0.1) == 0.0        # nothing clearly useless
    assert auto_threshold([0.05, 0.06], cap=0.1) == 0.0            # no clear gap


def tree(edges, f):
    T = nx.Graph()
    T.add_edges_from(edges)
    return T, f


def test_algorithm_1_walks_the_axis_of_a_biped():
    """head - neck - shoulders (2 arms) - pelvis (2 legs): the axis stops at the pelvis."""
    h, s, a_l, a_r, p, l_l, l_r = range(7)
    T, f = tree([(h, s), (s, a_l), (s, a_r), (s, p), (p, l_l), (p, l_r)],
                {h: 0, s: 1, a_l: 2, a_r: 2.1, p: 2.0, l_l: 3.5, l_r: 3.4})
    sym = symmetry_axis(T, h, f)
    assert sym["nodes"] == [h, s, p]
    assert [s["class_sizes"] for s in sym["steps"]] == [[2, 1], [2]]


def test_algorithm_1_tail_is_told_from_hind_legs_by_extent():
    h, s, f_l, f_r, p, h_l, h_r, t = range(8)
    T, f = tree([(h, s), (s, f_l), (s, f_r), (s, p), (p, h_l), (p, h_r), (p, t)],
                {h: 0, s: 1, f_l: 2, f_r: 2.05, p: 1.8, h_l: 2.8, h_r: 2.85, t: 4.5})
    sym = symmetry_axis(T, h, f)
    assert sym["nodes"] == [h, s, p, t]


def test_algorithm_1_pairs_limbs_by_their_length_when_it_is_given():
    """A bull's front legs span 0.05 and 0.09 of f (the paper's Dirichlet values leave a limb
    near the head almost flat in f), but they are as long as each other."""
    h, s, f_l, f_r, p, h_l, h_r = range(7)
    f = {h: 0, s: 5.85, f_l: 5.90, f_r: 5.94, p: 8.4, h_l: 10.43, h_r: 10.46}
    T, f = tree([(h, s), (s, f_l), (s, f_r), (s, p), (p, h_l), (p, h_r)], f)
    # in f the front legs are not alike (0.05 against 0.09): three singletons, two of them
    # leaves, and the axis goes on through the trunk without a girdle there
    in_f = symmetry_axis(T, h, f)
    assert in_f["steps"][0]["class_sizes"] == [1, 1, 1]
    lengths = {frozenset(e): x for e, x in {(h, s): 3.4, (s, f_l): 1.19, (s, f_r): 1.28, (s, p): 6.3,
                                            (p, h_l): 2.19, (p, h_r): 2.17}.items()}
    by_length = symmetry_axis(T, h, f, length=lambda u, w: lengths[frozenset((u, w))])
    assert [st["class_sizes"] for st in by_length["steps"]] == [[2, 1], [2]]
    assert by_length["nodes"] == [h, s, p]


def test_a_branch_length_adds_up_along_a_chain():
    # a leg whose arc was cut in two by a degree-2 node is as long as its two pieces
    T, f = tree([(0, 1), (1, 2), (2, 3), (1, 4)], {0: 0, 1: 1, 2: 1.5, 3: 2, 4: 2})
    L = {frozenset((1, 2)): 0.5, frozenset((2, 3)): 0.7, frozenset((1, 4)): 1.2, frozenset((0, 1)): 1}
    assert branch_signature(T, 2, 1, f, lambda u, w: L[frozenset((u, w))]) == (0, 1, 1.2)
    assert branch_signature(T, 2, 1, f) == (0, 1, 1.0)


def test_algorithm_1_reports_radial_symmetry():
    edges = [(0, 1)] + [(1, 2 + k) for k in range(8)]
    f = {0: 0, 1: 1, **{2 + k: 2 + 0.01 * k for k in range(8)}}
    T, f = tree(edges, f)
    sym = symmetry_axis(T, 0, f)
    assert sym["radial"]["size"] == 8 and sym["nodes"] == [0, 1]


def test_sphere_with_k_limbs_gives_k_plus_one_leaves():
    """The harmonic field's graph of a body with k limbs is a tree with k + 1 leaves (the head
    and one per limb; with fewer than 5 arms the body's bottom between them is an extremity too)."""
    from _meshes import octopus
    from skelframe.pipeline import Pipeline

    for arms in (5, 6, 8):
        v, fa, head = octopus(arms=arms, res=56)
        res = Pipeline({"template": {"name": "none"}, "export": {"formats": ["json"]}}).run(Mesh(v, fa), head)
        G = res.graph.graph
        assert nx.is_tree(G)
        assert len(res.endpoints.vertices) == arms
        assert sum(1 for u in G if G.degree(u) == 1) == arms + 1


def test_multiresolution_removes_arcs_lightest_first_down_to_one(fox):
    from skelframe.pipeline import Pipeline

    res = Pipeline({"template": {"name": "none"}, "export": {"formats": ["json"]},
                    "graph": {"sigma": 0.0, "beta": 0.0}}).run(fox, 148)
    G = res.graph.graph
    seq = multiresolution(G, protected={res.graph.head_node})
    assert seq[0][1].number_of_edges() == G.number_of_edges()
    assert seq[-1][1].number_of_edges() == 1
    arcs = [g.number_of_edges() for _, g in seq]
    assert all(b < a for a, b in zip(arcs, arcs[1:]))          # every step removes an arc
    assert all(res.graph.head_node in g for _, g in seq)          # the head stays
    assert G.number_of_edges() == seq[0][1].number_of_edges()     # the input is untouched
