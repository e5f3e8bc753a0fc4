"""skelframe.tools.evaluation: metrics on hand-made skeletons with known answers, and the real files."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from skelframe import Mesh, Skeleton, SkelframeError
from skelframe.tools import evaluation
from skelframe.tools.evaluation import (
    BONE_STEP, MAX_BONE_SAMPLES, anatomy_parameters, chamfer_b2b, chamfer_j2b, chamfer_j2j,
    clean_skeleton, evaluate, evaluate_files, format_report, joint_prf, limb_groups,
    read_skeleton, sample_bones,
)

from conftest import EXAMPLE_MESH, ROOT, shared


def box(side=10.0):
    """A cube [0, side]^3 as a mesh (only its bounding box matters here)."""
    v = np.array([[x, y, z] for x in (0, side) for y in (0, side) for z in (0, side)], float)
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return Mesh(v, f)


def chain():
    """Four joints inside the box: a root, a spine and two children."""
    c = np.array([[5, 3, 5], [5, 5, 5], [3, 7, 5], [7, 7, 5]], float)
    return Skeleton(c, [-1, 0, 1, 1], names=("hips", "spine", "arm_l", "arm_r"))


def shifted(sk, d):
    return Skeleton(sk.joints + d, sk.parents, names=sk.names, labels=sk.labels)


def test_identical_skeletons_give_zero_and_f1_one():
    sk, mesh = chain(), box()
    r = evaluate(sk, sk, mesh)
    m = r["metrics"]
    assert m["cd_j2j"] == 0 and m["cd_j2b"] == 0 and m["cd_b2b"] == 0
    assert m["precision"] == m["recall"] == m["f1"] == 1.0


def test_shift_gives_cd_j2j_in_percent_of_the_largest_side():
    sk, mesh = chain(), box(10.0)
    d = 0.3  # smaller than half the joint spacing: every nearest joint is its own copy
    r = evaluate(shifted(sk, [0, 0, d]), sk, mesh)
    assert r["metrics"]["cd_j2j"] == pytest.approx(d / 10.0 * 100)
    # bones are parallel to the shift's normal plane: every distance is exactly d
    assert r["metrics"]["cd_j2b"] == pytest.approx(d / 10.0 * 100)
    assert r["metrics"]["cd_b2b"] == pytest.approx(d / 10.0 * 100, rel=1e-6)


def test_precision_recall_at_tolerance():
    p = np.array([[0, 0, 0], [10, 0, 0]], float)
    t = np.array([[0.4, 0, 0], [5, 0, 0], [20, 0, 0]], float)
    prec, rec, f1 = joint_prf(p, t, tol=0.5)
    assert prec == pytest.approx(0.5) and rec == pytest.approx(1 / 3)
    assert f1 == pytest.approx(2 * 0.5 / 3 / (0.5 + 1 / 3))
    assert joint_prf(p, t + 100, 0.5) == (0.0, 0.0, 0.0)


def test_j2b_and_b2b_know_their_answers():
    a = Skeleton([[0, 0, 0], [4, 0, 0]], [-1, 0])
    b = Skeleton([[0, 1, 0], [4, 1, 0]], [-1, 0])
    assert chamfer_j2j(a.joints, b.joints) == pytest.approx(1.0)
    assert chamfer_j2b(a, b) == pytest.approx(1.0)
    assert chamfer_b2b(a, b, 0.01) == pytest.approx(1.0)
    # a joint in the middle of the other's bone: 0 joint-to-bone, not 0 joint-to-joint
    c = Skeleton([[0, 0, 0], [2, 0, 0], [4, 0, 0]], [-1, 0, 1])
    assert chamfer_j2b(a, c) == pytest.approx(0.0)
    assert chamfer_j2j(a.joints, c.joints) > 0
    single = Skeleton([[0, 0, 0]], [-1])
    assert chamfer_j2b(a, single) is None and chamfer_b2b(single, a, 0.1) is None


def test_dup_joints_are_merged_and_change_nothing():
    sk, mesh = chain(), box()
    c = np.vstack([sk.joints, sk.joints[1] + 1e-4, sk.joints[1] + [0.02, 0, 0]])
    dup = Skeleton(c, [-1, 0, 1, 1, 1, 1], names=sk.names + ("spine_dup_0", "spine_dup_1"))
    cleaned, info = clean_skeleton(dup, mesh)
    assert cleaned.n_joints == 4 and info["merged"] == ["spine_dup_0", "spine_dup_1"]
    r = evaluate(dup, sk, mesh)
    assert r["metrics"]["cd_j2j"] == 0 and r["metrics"]["f1"] == 1.0
    assert r["pred"]["joints"] == 6 and r["pred"]["joints_used"] == 4


def test_children_of_a_dup_are_reparented():
    c = np.array([[5, 5, 5], [5, 5, 5], [5, 8, 5]], float)
    sk = Skeleton(c, [-1, 0, 1], names=("a", "a_dup_0", "b"))
    cleaned, _ = clean_skeleton(sk, box())
    assert cleaned.names == ("a", "b") and list(cleaned.parents) == [-1, 0]


def test_a_floor_root_is_dropped():
    sk, mesh = chain(), box()
    c = np.vstack([[5, 0, 5], sk.joints])       # on the floor of the box, one child
    floor = Skeleton(c, [-1, 0, 1, 2, 2], names=("root",) + sk.names)
    cleaned, info = clean_skeleton(floor, mesh)
    assert info["dropped_roots"] == ["root"] and cleaned.names == sk.names
    assert evaluate(floor, sk, mesh)["metrics"]["cd_b2b"] == 0
    # a root inside the mesh stays
    assert clean_skeleton(sk, mesh)[1]["dropped_roots"] == []


def quadruped(labels=True, lift=0.0):
    """A box-shaped quadruped standing on y = 0, facing +z, labelled like the templates."""
    rows = [  # name, label, parent, position
        ("hips", "hips", -1, (0, 6, 0)), ("spine", "spine_01", 0, (0, 6.5, 5)),
        ("neck", "neck", 1, (0, 7, 10)), ("head", "head", 2, (0, 8, 12)),
        ("shoulder_l", "shoulder_l", 1, (1, 7, 9)), ("upper_arm_l", "upper_arm_l", 4, (1, 5 + lift, 9)),
        ("hand_l", "hand_l", 5, (1, 0, 9)),
        ("shoulder_r", "shoulder_r", 1, (-1, 7, 9)), ("upper_arm_r", "upper_arm_r", 7, (-1, 5 + lift, 9)),
        ("hand_r", "hand_r", 8, (-1, 0, 9)),
        ("hip_l", "hip_l", 0, (1, 6, 0)), ("thigh_l", "thigh_l", 10, (1, 5, -1)),
        ("foot_l", "foot_l", 11, (1, 0, -1)),
        ("hip_r", "hip_r", 0, (-1, 6, 0)), ("thigh_r", "thigh_r", 13, (-1, 5, -1)),
        ("foot_r", "foot_r", 14, (-1, 0, -1)),
    ]
    names = tuple(r[0] if labels else f"joint_{i:03d}" for i, r in enumerate(rows))
    labs = tuple(r[1] if labels else "" for r in rows)
    return Skeleton(np.array([r[3] for r in rows], float), [r[2] for r in rows], names=names, labels=labs)


def test_anatomy_from_labels():
    v = np.array([[x, y, z] for x in (-2, 2) for y in (0, 9) for z in (-2, 13)], float)
    mesh = Mesh(v, [[0, 1, 2]])
    sk = quadruped()
    limbs = limb_groups(sk)
    assert limbs["source"] == "labels"
    assert sorted(sk.names[r] for r, _ in limbs["front"]) == ["upper_arm_l", "upper_arm_r"]
    assert sorted(sk.names[r] for r, _ in limbs["hind"]) == ["thigh_l", "thigh_r"]
    a = anatomy_parameters(sk, mesh)
    assert a["up"] == [0.0, 1.0, 0.0]
    assert a["spine_tilt"] == pytest.approx(1.0)              # hips 5 high, shoulders 5 high
    assert a["legs_height"] == pytest.approx(5 / 10)          # spine length 10
    r = evaluate(quadruped(lift=1.0), sk, mesh)
    assert r["anatomy"]["pred"]["spine_tilt"] == pytest.approx(5 / 6)
    assert r["anatomy"]["diff_percent"]["spine_tilt"] == pytest.approx(100 * (5 / 6 - 1))


def test_anatomy_is_na_without_names():
    v = np.array([[x, y, z] for x in (-2, 2) for y in (0, 9) for z in (-2, 13)], float)
    r = evaluate(quadruped(labels=False), quadruped(), Mesh(v, [[0, 1, 2]]))
    assert r["anatomy"]["pred"]["spine_tilt"] is None
    assert r["anatomy"]["pred"]["reason"]
    assert r["anatomy"]["diff_percent"]["spine_tilt"] is None
    assert "n/a" in format_report(r)


def test_fox_artist_skeleton_parses_and_names_its_limbs(fox):
    sk = read_skeleton(ROOT / "examples" / "fox" / "fox_artist_skeleton.json")
    assert sk.n_joints == 24
    cleaned, info = clean_skeleton(sk, fox)
    assert info["dropped_roots"] == ["_rootJoint"] and "b_Root_00" in info["merged"]
    a = anatomy_parameters(cleaned, fox)
    assert a["source"] == "names" and a["up"] == [0.0, 1.0, 0.0]
    assert sorted(a["hips"]) == ["b_LeftLeg01_015", "b_RightLeg01_019"]
    assert sorted(a["shoulders"]) == ["b_LeftUpperArm_09", "b_RightUpperArm_06"]
    assert 0.8 < a["spine_tilt"] < 1.2 and 0.8 < a["legs_height"] < 1.3


@pytest.mark.parametrize("name", ["fox", "rignet_2982", "brainstem"])
def test_shared_artist_skeletons_parse(name):
    row = shared(name)                         # the fox's comes with the project
    path = row["truth"]
    sk = read_skeleton(path)
    assert sk.n_joints == len(json.loads(path.read_text())["joints"])
    r = evaluate_files(path, path, row["path"])
    assert r["metrics"]["cd_j2j"] == 0 and r["metrics"]["f1"] == 1
    if name == "rignet_2982":
        assert len(r["truth"]["merged"]) == 7 and r["truth"]["joints_used"] == 20
    json.dumps(r)   # JSON-serialisable for --json


def test_eval_cli_on_fox(tmp_path, capsys):
    from skelframe.cli import main

    truth = ROOT / "examples" / "fox" / "fox_artist_skeleton.json"
    doc = json.loads(truth.read_text())
    for j in doc["joints"]:
        j["position"][1] += 1.5473  # 1 % of the fox's largest side (154.73)
    pred = tmp_path / "pred.json"
    pred.write_text(json.dumps(doc))
    assert main(["eval", str(pred), str(truth), "--mesh", str(EXAMPLE_MESH)]) == 0
    out = capsys.readouterr().out
    assert "CD-J2J       1.00 %" in out and "spine tilt" in out
    assert main(["eval", str(pred), str(truth), "--mesh", str(EXAMPLE_MESH), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["metrics"]["f1"] == 1.0


@pytest.mark.parametrize("content, message", [
    (None, "no such file"), ("{not json", "bad JSON"), ('{"joints": []}', "no joints"),
    ('[1, 2]', "no joints"), ('{"joints": [{"name": "a", "parent": 3, "position": [0, 0, 0]}]}', "invalid parent"),
    ('{"joints": [{"name": "a", "parent": -1, "position": [0, 0]}]}', "3 finite numbers"),
])
def test_bad_files_are_one_line_errors(tmp_path, content, message):
    path = tmp_path / "s.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(SkelframeError, match=message) as exc:
        read_skeleton(path)
    assert "\n" not in str(exc.value)


def test_names_as_parents_and_children_first_are_reordered(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"joints": [
        {"name": "b", "parent": "a", "position": [0, 1, 0]},
        {"name": "a", "parent": None, "position": [0, 0, 0]}]}))
    sk = read_skeleton(path)
    assert sk.names == ("a", "b") and list(sk.parents) == [-1, 0]


# -- skeletons and meshes in different units ------------------------------------------------
FOX_TRUTH = ROOT / "examples" / "fox" / "fox_artist_skeleton.json"


def scaled_mesh(mesh, factor):
    return Mesh(mesh.vertices * factor, mesh.faces)


def test_bone_samples_are_bounded_whatever_the_units(fox, monkeypatch):
    """The fox's skeleton against a mesh 850 times smaller (the horse) asked for a million
    samples per skeleton at BONE_STEP of the mesh, and the KD-tree query on them ran for
    more than ten minutes."""
    sk = read_skeleton(FOX_TRUTH)
    step = BONE_STEP * fox.scale / 850
    n_bones = len(sk.bones)
    samples = sample_bones(sk, step)
    assert len(samples) <= MAX_BONE_SAMPLES + 2 * n_bones
    # still along the bones, end points included
    ends = sk.joints[sk.bones.ravel()]
    assert np.abs(ends[:, None, :] - samples[None, :, :]).max(axis=2).min(axis=1).max() == 0
    seen = []
    real = evaluation._nearest

    def spy(p, q, *args, **kw):
        seen.append((len(p), len(q)))
        assert max(len(p), len(q)) <= MAX_BONE_SAMPLES + 2 * n_bones, "unbounded query"
        return real(p, q, *args, **kw)

    monkeypatch.setattr(evaluation, "_nearest", spy)
    moved = shifted(sk, [0.01 * fox.scale, 0, 0])
    expected = chamfer_b2b(moved, sk, BONE_STEP * fox.scale)   # the same figure, sampled coarser
    assert chamfer_b2b(moved, sk, step) == pytest.approx(expected, rel=0.02)
    assert seen
    # where the cap does not bite (the mesh's own units), the samples are exactly as before
    plain = sample_bones(sk, BONE_STEP * fox.scale)
    np.testing.assert_array_equal(plain, sample_bones(sk, BONE_STEP * fox.scale, max_samples=10**9))
    assert len(plain) < MAX_BONE_SAMPLES / 10


def test_nearest_point_queries_honour_ctrl_c():
    """One KD-tree query over all the points is a single C call: Ctrl-C waited for its end
    (here 20 s, on points of one line queried from a parallel line, the worst case for the
    tree). Chunked, the interrupt is raised within a chunk's time."""
    import _thread

    q = np.linspace(0, 1, 100_000)[:, None] * [1.0, 1.0, 1.0]
    p = np.linspace(0, 1, 40_000)[:, None] * [1.0, 1.0, 1.0] + [0.3, -0.3, 0.0]
    evaluation._nearest(p[:1], q)   # imports scipy.spatial first: the interrupt must hit the query
    # a process started in the background by a non-interactive shell ignores SIGINT, and then
    # interrupt_main does nothing: give it Python's own handler for the test
    old_handler = signal.signal(signal.SIGINT, signal.default_int_handler)
    delay = 0.3
    timer = threading.Timer(delay, _thread.interrupt_main)
    start = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            deadline = start + 120
            while time.perf_counter() < deadline:   # the interrupt must land in here
                evaluation._nearest(p, q)
        latency = time.perf_counter() - start - delay
    finally:
        timer.cancel()
        timer.join()
        signal.signal(signal.SIGINT, old_handler)
    assert latency < 3.0, f"Ctrl-C took {latency:.1f} s to be honoured"


@pytest.mark.parametrize("factor", [0.1, 1 / 850])
def test_a_skeleton_in_other_units_than_the_mesh_is_refused(fox, factor):
    sk = read_skeleton(FOX_TRUTH)
    with pytest.raises(SkelframeError, match="outside the mesh's bounding box") as exc:
        evaluate(sk, sk, scaled_mesh(fox, factor))
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("pred skeleton") and "units" in msg
    # the truth alone in other units is refused too
    with pytest.raises(SkelframeError, match="^truth skeleton"):
        evaluate(sk, Skeleton(sk.joints / factor, sk.parents, names=sk.names), fox)


def test_a_skeleton_slightly_outside_the_box_is_still_evaluated(fox):
    sk = read_skeleton(FOX_TRUTH)
    r = evaluate(shifted(sk, [0, 0.05 * fox.scale, 0]), sk, fox)   # 5 % up: still in the grown box
    assert r["warnings"] == [] and 4 < r["metrics"]["cd_j2j"] < 6


def test_a_skeleton_much_smaller_than_the_mesh_is_warned_about(fox):
    sk = read_skeleton(FOX_TRUTH)
    r = evaluate(sk, sk, scaled_mesh(fox, 10.0))
    assert len(r["warnings"]) == 2
    assert r["warnings"][0].startswith("pred skeleton spans only 6.")
    assert all("\n" not in w and "units" in w for w in r["warnings"])
    assert evaluate(sk, sk, fox)["warnings"] == []


def test_eval_cli_on_a_mesh_in_other_units_fails_fast(tmp_path, fox):
    """``skelframe eval`` with a mesh 850 times smaller than the skeletons: a one-line error
    in well under a second, where it used to run for more than ten minutes."""
    from test_meshio import ply_binary_bytes

    mesh = tmp_path / "small.ply"
    mesh.write_bytes(ply_binary_bytes(fox.vertices / 850, fox.faces))
    doc = json.loads(FOX_TRUTH.read_text())
    for j in doc["joints"]:
        j["position"][0] += 1.5   # a prediction: not the truth itself, whose queries are trivial
    pred = tmp_path / "pred.json"
    pred.write_text(json.dumps(doc))
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "skelframe.cli", "eval", str(pred), str(FOX_TRUTH),
                        "--mesh", str(mesh)], capture_output=True, text=True, timeout=60, cwd=ROOT)
    seconds = time.perf_counter() - t0
    assert r.returncode == 2, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("error: pred skeleton: 24 of 24 joints lie outside the mesh's bounding box")
    assert r.stdout == ""
    assert seconds < 30


def test_eval_cli_prints_warnings_on_stderr(tmp_path, fox, capsys):
    from skelframe.cli import main
    from test_meshio import ply_binary_bytes

    mesh = tmp_path / "big.ply"
    mesh.write_bytes(ply_binary_bytes(fox.vertices * 10, fox.faces))
    assert main(["eval", str(FOX_TRUTH), str(FOX_TRUTH), "--mesh", str(mesh)]) == 0
    out, err = capsys.readouterr()
    assert "CD-J2J" in out and "warning:" not in out
    lines = err.splitlines()
    assert len(lines) == 2 and all(ln.startswith("warning: ") for ln in lines)
    assert main(["eval", str(FOX_TRUTH), str(FOX_TRUTH), "--mesh", str(mesh), "--json"]) == 0
    out, err = capsys.readouterr()
    assert len(json.loads(out)["warnings"]) == 2 and len(err.splitlines()) == 2
