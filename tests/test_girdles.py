"""Girdles: a class of three like branches is a mirror pair and a midline part."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from skelframe import Pipeline
from skelframe_plugins.toolkit.anatomy import _pair_of_three


def _body(tips: dict):
    """A stand-in BodyGraph: node 0 branches into the given leaves (tip positions)."""
    pos = {w: np.asarray(p, dtype=float) for w, p in tips.items()}
    return SimpleNamespace(pos=pos, farthest_leaf_path=lambda u, w: [u, w])


@pytest.mark.parametrize("tail", [1, 2, 3])
def test_the_midline_branch_is_the_one_equidistant_from_the_others(tail):
    # two feet either side of the mirror plane x = 0 and a tail on it, whichever node ids
    feet = [w for w in (1, 2, 3) if w != tail]
    tips = {feet[0]: (-0.3, 0.0, -1.0), feet[1]: (0.32, 0.0, -1.05), tail: (0.01, 0.9, -1.4)}
    assert _pair_of_three(_body(tips), 0, [1, 2, 3]) == sorted(feet)


def test_husky_hind_legs_and_tail_make_a_quadruped(load_shared):
    mesh, row = load_shared("q_husky")
    res = Pipeline({"export": {"formats": ["json"]}}).run(mesh, head=row["head"])
    sk = res.skeleton
    assert sk.template == "quadruped", res.info["template"]
    names = set(sk.names)
    assert {"toe_l", "toe_r", "hand_l", "hand_r", "tail_01"} <= names
    assert not [d for d in res.info["dropped_endpoints"] if d["stage"] != "graph"]


def test_bull_front_legs_are_alike_by_length_and_make_a_quadruped(load_shared):
    # the paper's Dirichlet values leave the bull's front legs almost flat in f (0.05 and 0.09
    # of 10): alike by the length of their centre lines, they are the front girdle
    mesh, row = load_shared("q_bull")
    res = Pipeline({"export": {"formats": ["json"]}}).run(mesh, head=row["head"])
    sk = res.skeleton
    assert sk.template == "quadruped", res.info["template"]
    assert {"hand_l", "hand_r", "toe_l", "toe_r"} <= set(sk.names)
    first = res.info["template"]["candidates"]["quadruped"]["class_sizes"][0]
    assert first[0] == 2
