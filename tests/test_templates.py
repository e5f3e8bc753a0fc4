"""Anatomy templates: detection, names, left and right from the body itself, determinism."""
import numpy as np
import pytest

from _meshes import octopus
from skelframe.artifacts import Mesh
from skelframe.errors import StageError
from skelframe.pipeline import Pipeline

QUAD_NAMES = {"hips", "spine_01", "spine_02", "spine_03", "chest", "neck", "head",
              "shoulder_l", "shoulder_r", "upper_arm_l", "upper_arm_r", "forearm_l", "forearm_r",
              "hand_l", "hand_r", "hip_l", "hip_r", "thigh_l", "thigh_r", "shin_l", "shin_r",
              "foot_l", "foot_r", "toe_l", "toe_r", "tail_01", "tail_02", "tail_03"}


def run(mesh, head, **cfg):
    return Pipeline({"export": {"formats": ["json"]}, **cfg}).run(mesh, head)


def joints(res):
    sk = res.skeleton
    return {n: sk.joints[i] for i, n in enumerate(sk.names)}


def test_fox_is_detected_as_a_quadruped_with_the_evidence(fox):
    res = run(fox, 148)
    assert res.skeleton.template == "quadruped"
    dec = res.info["template"]
    assert dec["chosen"] == "quadruped"
    q = dec["candidates"]["quadruped"]
    assert q["dot_hips"] > 0.8 and q["dot_shoulders"] > 0.8          # section 4.1
    assert dec["candidates"]["biped"]["score"] < q["score"]


def test_quadruped_names_and_hierarchy(fox):
    res = run(fox, 148)
    sk = res.skeleton
    assert set(sk.names) == QUAD_NAMES
    assert sk.labels == sk.names
    parent = {sk.names[i]: sk.names[p] for i, p in enumerate(sk.parents) if p >= 0}
    assert sk.names[int(np.flatnonzero(sk.parents < 0)[0])] == "hips"
    assert parent["shoulder_l"] == "chest" and parent["upper_arm_l"] == "shoulder_l"
    assert parent["hip_r"] == "hips" and parent["thigh_r"] == "hip_r"
    assert parent["tail_01"] == "hips" and parent["neck"] == "chest"


def test_left_and_right_come_from_the_body_not_the_axes(fox):
    """The fox faces +Z with +Y up: its left is +X, as in the artist's rig. Turned on its
    side (Z up) or mirrored, the names follow the body."""
    j = joints(run(fox, 148))
    for side, sign in (("l", 1), ("r", -1)):
        for part in ("upper_arm", "thigh", "toe"):
            assert np.sign(j[f"{part}_{side}"][0]) == sign
    # a quarter turn about X: +Y up becomes +Z up
    R = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float)
    turned = Mesh(fox.vertices @ R.T, fox.faces)
    jt = joints(run(turned, 148))
    for name in ("upper_arm_l", "thigh_r", "head", "hips"):
        np.testing.assert_allclose(jt[name], j[name] @ R.T, atol=1e-6 * fox.scale)
    # mirrored (x -> -x, faces flipped): what was the right leg is now on the left
    mirrored = Mesh(fox.vertices * [-1, 1, 1], fox.faces[:, ::-1])
    jm = joints(run(mirrored, 148))
    assert jm["upper_arm_l"][0] > 0 and jm["upper_arm_r"][0] < 0


def test_pelvis_and_spine_lie_toward_the_back(fox):
    """Section 4.2: the pelvis moves up from the trunk's centre line, the spine joints too."""
    res = run(fox, 148)
    raw = run(fox, 148, template={"name": "none"}).skeleton
    j = joints(res)
    up = np.array([0, 1.0, 0])
    belly_to_back = [j[n] @ up for n in ("spine_01", "spine_02", "spine_03")]
    # the raw embedding's axis joints (contour centres) are lower
    axis = raw.joints[raw.info["axis_joints"]]
    assert np.mean(belly_to_back) > np.median(axis @ up)


def test_names_are_stable_across_runs(fox):
    a, b = run(fox, 148).skeleton, run(fox, 148).skeleton
    assert a.names == b.names
    assert np.array_equal(a.joints, b.joints)


def test_octopus_is_radial_with_eight_arms():
    v, f, head = octopus()
    res = run(Mesh(v, f), head)
    sk = res.skeleton
    assert sk.template == "radial"
    assert res.info["template"]["candidates"]["radial"]["radial_class"] == 8
    arms = sorted({n[:6] for n in sk.names if n.startswith("arm_")})
    assert arms == [f"arm_{k:02d}" for k in range(1, 9)]
    assert sk.names[int(np.flatnonzero(sk.parents < 0)[0])] == "body"
    # every arm is a chain from the body
    for a in arms:
        first = sk.names.index(f"{a}_01")
        assert sk.names[sk.parents[first]] == "body"


def test_asking_for_a_template_that_does_not_fit_is_a_clear_error():
    v, f, head = octopus(arms=8)
    with pytest.raises(StageError, match="shoulders and hips"):
        run(Mesh(v, f), head, template={"name": "quadruped"})


@pytest.mark.parametrize("name, template", [("homer", "biped"), ("horse", "quadruped"),
                                            ("rignet_2982", "quadruped"), ("spot", "quadruped")])
def test_dev_meshes_get_their_kind(load_shared, name, template):
    mesh, row = load_shared(name)
    res = run(mesh, row["head"])
    assert res.skeleton.template == template, res.info["template"]


def test_biped_names(load_shared):
    mesh, row = load_shared("homer")
    sk = run(mesh, row["head"]).skeleton
    for n in ("hips", "spine_01", "chest", "neck", "head", "shoulder_l", "upper_arm_r", "forearm_l",
              "hand_r", "thigh_l", "shin_r", "foot_l", "toe_r"):
        assert n in sk.names


@pytest.mark.parametrize("name, forward", [("homer", [0, 0, 1]), ("brainstem", [0, -1, 0])])
def test_bipeds_face_where_their_feet_point(load_shared, name, forward):
    """Homer faces +Z (Y up: his hands are held out in front, at +Z); brainstem faces -Y (Z
    up: the artist's toe joint lies at -Y of the ankle). (The mid-stride TOSCA gorilla is
    still faced the wrong way; see the facing() docstring.)"""
    mesh, row = load_shared(name)
    res = run(mesh, row["head"])
    fr = res.skeleton.info["frame"]
    assert np.dot(fr["forward"], forward) > 0.9, fr
    j = joints(res)
    left = np.cross(fr["up"], fr["forward"])
    assert (j["hand_l"] - j["hand_r"]) @ left > 0


def test_radial_arm_names_survive_rounding_noise(load_shared):
    # the first arm's own angle is ~1e-16 and used to wrap to 2 pi under noise of that size,
    # renaming every arm (the flamingo's toes changed names with a 1e-13 change of Laplacian)
    mesh, row = load_shared("flamingo")
    runs = []
    for seed in range(6):
        noise = np.random.default_rng(seed).normal(scale=1e-13 * mesh.scale, size=mesh.vertices.shape)
        m = Mesh(mesh.vertices + noise, mesh.faces)
        runs.append(Pipeline({"template": {"name": "radial"}}).run(m, row["head"]).skeleton)
    for sk in runs[1:]:
        assert list(sk.names) == list(runs[0].names)
        assert np.abs(sk.joints - runs[0].joints).max() < 1e-9 * mesh.scale


def test_the_decision_records_its_confidence_and_abstains_below_the_threshold(fox):
    dec = run(fox, 148).info["template"]
    q, b = dec["candidates"]["quadruped"]["score"], dec["candidates"]["biped"]["score"]
    assert dec["confidence"] == pytest.approx(q - b, abs=1e-4) and dec["confidence"] > 0.5
    # the same run, asked for more certainty than it has: the plain graph skeleton, and why
    res = run(fox, 148, template={"name": "auto", "min_confidence": 0.99})
    dec = res.info["template"]
    assert res.skeleton.template == "none" and dec["chosen"] == "none"
    assert dec["abstained_from"] == "quadruped"
    assert "below template.min_confidence 0.99" in dec["reason"]
    assert res.config["template"] == {"name": "none"}


@pytest.mark.parametrize("bad", [-0.1, 1.5, "high", True])
def test_min_confidence_must_be_a_number_in_0_1(bad):
    from skelframe.errors import ConfigError

    with pytest.raises(ConfigError, match="template.min_confidence"):
        Pipeline({"template": {"name": "auto", "min_confidence": bad}})


def test_radial_scores_the_arms_a_bilateral_body_cannot_explain():
    # eight like arms: (8 - 3) / 8; a class of three (a pair and a tail) would score 0
    v, f, head = octopus()
    dec = run(Mesh(v, f), head).info["template"]
    assert dec["candidates"]["radial"]["score"] == pytest.approx(5 / 8, abs=1e-4)
    assert dec["chosen"] == "radial" and dec["confidence"] == pytest.approx(5 / 8, abs=1e-4)


def _artist(row):
    import json

    d = json.loads(row["truth"].read_text())
    return {j["name"]: np.asarray(j["position"], float) for j in d["joints"]}


@pytest.mark.parametrize("name, pairs, tol", [
    # the artist's hip and shoulder joints, and how close (in % of the largest side) skelframe's
    # come to them; the crotch and the armpit, where the old rule put them, were 2.5-8 % away
    ("godot_mannequiny", {"thigh_l": "thigh.l", "thigh_r": "thigh.r", "hips": "pelvis",
                          "upper_arm_l": "upperarm.l", "upper_arm_r": "upperarm.r"}, 1.5),
    ("q_knight", {"thigh_l": "UpperLeg.L", "thigh_r": "UpperLeg.R",
                  "upper_arm_l": "UpperArm.L", "upper_arm_r": "UpperArm.R",
                  "shoulder_l": "Shoulder.L", "shoulder_r": "Shoulder.R"}, 4.0),
])
def test_biped_hips_and_shoulders_sit_where_the_artist_put_them(load_shared, name, pairs, tol):
    """Hip joints at the thighs' centres one thigh radius above the crotch (not at the crotch
    where the legs part), the pelvis between them, and the shoulder joints inside the deltoid,
    an arm radius in from the armpit, with the clavicle halfway from the spine."""
    mesh, row = load_shared(name)
    res = run(mesh, row["head"])
    assert res.skeleton.template == "biped"
    j, art = joints(res), _artist(row)
    size = float(np.ptp(mesh.vertices, axis=0).max())
    far = {ours: round(float(np.linalg.norm(j[ours] - art[theirs])) / size * 100, 2) for ours, theirs in pairs.items()}
    assert max(far.values()) < tol, far


def test_biped_pelvis_lies_between_the_hip_joints_above_the_crotch(load_shared):
    mesh, row = load_shared("homer")
    res = run(mesh, row["head"])
    j = joints(res)
    up = np.asarray(res.skeleton.info["frame"]["up"])
    left = np.asarray(res.skeleton.info["frame"]["left"])
    assert np.allclose(j["hips"], (j["thigh_l"] + j["thigh_r"]) / 2)
    for sd in "lr":
        assert (j[f"thigh_{sd}"] - j[f"shin_{sd}"]) @ up > 0
        # the clavicle between the spine and the shoulder joint, the shoulder inside the arm's root
        s = np.sign((j[f"upper_arm_{sd}"] - j["chest"]) @ left)
        assert 0 < s * (j[f"shoulder_{sd}"] - j["chest"]) @ left < s * (j[f"upper_arm_{sd}"] - j["chest"]) @ left


@pytest.mark.parametrize("name, biped", [("q_dolphin", False), ("phoenix_bird", False),
                                         ("godot_mannequiny", True), ("q_knight", True)])
def test_a_biped_stands_on_hind_limbs_at_least_half_its_trunk(load_shared, name, biped):
    """A dolphin's flukes and a flying bird's tail feathers pair up like legs but are far
    shorter than the trunk: the biped template does not take them, and the run abstains."""
    mesh, row = load_shared(name)
    res = Pipeline({"skinning": {"name": "none"}, "export": {"formats": ["json"]}}).run(mesh, row["head"])
    ev = res.info["template"]["candidates"]["biped"]
    assert (ev["legs_to_trunk"] >= 0.5) is biped
    assert (ev["score"] > 0) is biped
    assert (res.skeleton.template == "biped") is biped
    if not biped:
        assert "too short to stand on" in ev["why"] and res.skeleton.template == "none"


def test_the_synthetic_biped_is_a_biped():
    """The contract checks' stand-in for a biped (skelframe._examples.biped) is one."""
    from skelframe import _examples

    v, f, head = _examples.biped()
    res = run(Mesh(v, f), head)
    assert res.skeleton.template == "biped"
    assert res.info["template"]["candidates"]["biped"]["legs_to_trunk"] > 1.0
