"""The BVH exporter, read back with the independent parser bvhio (and Blender when present)."""
from __future__ import annotations

import io
import locale
import re

import bvhio
import numpy as np
import pytest

from _builders import fox_skeleton, run_result
from skelframe.artifacts import Skeleton
from skelframe.errors import ConfigError
from skelframe_plugins.exporters import bvh as export_bvh
from skelframe_plugins.exporters.bvh import (
    END_SITE_FRACTION, END_SITE_MIN, BvhExporter, bvh_names, end_site_offsets,
)

#: Blender's BVH importer takes a bone whose tail is within this distance of its head (in the
#: file's units) for a zero-length bone and moves the tail 0.1 units up
BLENDER_ZERO_LENGTH = 0.001
from skelframe_plugins.exporters.usd import convert_points


NUMBER = re.compile(r"-?\d+(\.\d+)?")


@pytest.fixture(scope="module")
def fox_result(fox):
    return run_result(fox, fox_skeleton())


def bvhio_joints(path, frame=None) -> dict:
    """name -> (world position (3,), parent name or None) from bvhio's rest pose or a frame."""
    root = bvhio.readAsHierarchy(str(path))
    if frame is not None:
        root.loadPose(frame)
    out = {}
    for joint, *_ in root.layout():
        out[joint.Name] = (np.array(joint.PositionWorld, dtype=np.float64),
                           joint.Parent.Name if joint.Parent is not None else None)
    return out


def motion(text: str) -> tuple[int, float, list[list[str]]]:
    """(declared frame count, frame time, the frame lines split) of a BVH text."""
    head, body = text.split("MOTION\n")
    lines = body.splitlines()
    frames = int(lines[0].split(":")[1])
    frame_time = float(lines[1].split(":")[1])
    return frames, frame_time, [ln.split() for ln in lines[2:] if ln.strip()]


def test_structure_for_picky_readers(tmp_path, fox_result):
    sk = fox_result.skeleton
    path = tmp_path / "skeleton.bvh"
    BvhExporter().write(fox_result, path)
    raw = path.read_bytes()
    assert b"\r" not in raw and raw.isascii()
    text = raw.decode()
    lines = [ln.strip() for ln in text.splitlines()]
    assert lines[0] == "HIERARCHY" and lines[1].startswith("ROOT ")
    assert sum(ln.startswith("ROOT ") for ln in lines) == 1
    assert sum(ln.startswith("JOINT ") for ln in lines) == sk.n_joints - 1
    assert sum(ln == "End Site" for ln in lines) == len(sk.leaves)
    chans = [ln for ln in lines if ln.startswith("CHANNELS")]
    assert chans[0] == "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
    assert all(c == "CHANNELS 3 Zrotation Xrotation Yrotation" for c in chans[1:])
    assert len(chans) == sk.n_joints
    assert text.count("{") == text.count("}") == sk.n_joints + len(sk.leaves)
    assert "#" not in text                                   # no comments
    frames, frame_time, rows = motion(text)
    assert frames == 1 == len(rows)                          # frame count matches the lines
    assert frame_time == pytest.approx(1 / 30)
    assert len(rows[0]) == 3 + 3 * sk.n_joints
    np.testing.assert_array_equal([float(x) for x in rows[0][:3]], sk.joints[0])
    assert all(x == "0" for x in rows[0][3:])


def test_bvhio_reads_the_same_skeleton(tmp_path, fox_result):
    sk = fox_result.skeleton
    path = tmp_path / "skeleton.bvh"
    BvhExporter().write(fox_result, path)
    names = bvh_names(sk.names)
    tol = 1e-6 * fox_result.mesh.scale     # bvhio computes in float32 (glm)
    bvh = bvhio.readAsBvh(str(path))
    assert bvh.FrameCount == 1 and len(bvh.Root.Keyframes) == 1
    for frame in (None, 0):                                   # rest pose and the one frame
        got = bvhio_joints(path, frame)
        assert list(got) == names
        for i, n in enumerate(names):
            assert got[n][1] == (names[sk.parents[i]] if sk.parents[i] >= 0 else None)
        np.testing.assert_allclose(np.array([got[n][0] for n in names]), sk.joints, rtol=0, atol=tol)


def float64_positions(text: str) -> list[np.ndarray]:
    """Joint world positions in file order, summing OFFSETs in float64 (End Sites skipped)."""
    out, stack, pending = [], [], None
    for ln in text.split("MOTION")[0].splitlines():
        s = ln.split()
        if not s:
            continue
        if s[0] in ("ROOT", "JOINT") or s[:2] == ["End", "Site"]:
            pending = s[0]
        elif s[0] == "OFFSET":
            base = stack[-1] if stack else np.zeros(3)
            pos = base + np.array([float(x) for x in s[1:4]])
            stack.append(pos)
            if pending != "End":
                out.append(pos)
        elif s[0] == "}":
            stack.pop()
    return out


def test_offsets_sum_to_the_positions_in_float64(tmp_path, fox_result):
    sk = fox_result.skeleton
    BvhExporter().write(fox_result, tmp_path / "s.bvh")
    text = (tmp_path / "s.bvh").read_text()
    # the fox skeleton is in depth-first order, which is the file's order
    np.testing.assert_allclose(np.array(float64_positions(text)), sk.joints, rtol=0,
                               atol=1e-12 * fox_result.mesh.scale)
    first = text.splitlines()[3].split()
    assert first[0] == "OFFSET"
    np.testing.assert_array_equal([float(x) for x in first[1:]], sk.joints[0])   # root: rest position


def test_names_are_safe_and_unique(tmp_path, fox):
    names = ("root", "arm.L", "hand:L tip", "arm:L", "3rd finger", "ünï")
    c = np.array([[0, 0, 0], [0, 1, 0], [0.5, 2, 0.25], [1, 1, 0], [1, 2, 0], [2, 2, 0]], float)
    sk = Skeleton(c, [-1, 0, 1, 0, 3, 4], names=names)
    safe = bvh_names(names)
    assert all(re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", n) for n in safe)
    assert len(set(safe)) == len(safe)
    assert safe[:3] == ["root", "arm_L", "hand_L_tip"] and safe[3] == "arm_L_2"
    BvhExporter().write(run_result(fox, sk), tmp_path / "s.bvh")
    got = bvhio_joints(tmp_path / "s.bvh")
    assert list(got) == safe
    np.testing.assert_allclose(np.array([got[n][0] for n in safe]), c, atol=1e-6)


def test_decimal_point_whatever_the_locale(tmp_path, fox):
    c = np.array([[1e-7, 2.5, -0.0], [0.5, 1e16, 3.0]])   # repr() would write 1e-07, -0.0, 1e+16
    sk = Skeleton(c, [-1, 0])
    old = locale.setlocale(locale.LC_NUMERIC)
    for name in ("de_DE.UTF-8", "fr_FR.UTF-8", "C.UTF-8", "C"):
        try:
            locale.setlocale(locale.LC_NUMERIC, name)
            break
        except locale.Error:
            continue
    try:
        BvhExporter().write(run_result(fox, sk), tmp_path / "s.bvh")
    finally:
        locale.setlocale(locale.LC_NUMERIC, old)
    text = (tmp_path / "s.bvh").read_text()
    for ln in text.splitlines():
        s = ln.split()
        if s and s[0] == "OFFSET":
            assert all(NUMBER.fullmatch(x) for x in s[1:]), ln      # no ',' no exponent no '-0'
            assert "-0" != s[1] and "," not in ln
    assert "OFFSET 0.0000001 2.5 0\n" in text
    np.testing.assert_allclose(np.array(float64_positions(text)), c, rtol=1e-15, atol=0)
    assert len(bvhio_joints(tmp_path / "s.bvh")) == 2


def test_scale_and_up_axis(tmp_path, fox_result):
    sk = fox_result.skeleton
    BvhExporter(scale=0.01, up_axis="Z").write(fox_result, tmp_path / "s.bvh")
    got = bvhio_joints(tmp_path / "s.bvh")
    expected = convert_points(sk.joints, 0.01, "Y", "Z")
    np.testing.assert_allclose(np.array([v[0] for v in got.values()]), expected,
                               atol=1e-6 * 0.01 * fox_result.mesh.scale)


def test_end_sites_point_along_the_bone():
    c = np.array([[0, 0, 0], [0, 2, 0], [0, 2, 0], [3, 0, 0]], float)
    parents = np.array([-1, 0, 1, 0])
    end = end_site_offsets(c, parents)
    # joint 2 sits on joint 1 (zero-length bone): it borrows the 0 -> 1 direction and length
    np.testing.assert_allclose(end[2], END_SITE_FRACTION * np.array([0, 2, 0]))
    np.testing.assert_allclose(end[3], END_SITE_FRACTION * np.array([3, 0, 0]))
    np.testing.assert_array_equal(end[:2], 0)
    single = end_site_offsets(np.zeros((1, 3)), [-1], up=np.array([0, 0, 1.0]))
    assert single[0, 2] > 0 and np.count_nonzero(single) == 1


def test_breadth_first_order_is_written_depth_first(tmp_path, fox):
    c = np.array([[0, 0, 0], [-1, 1, 0], [1, 1, 0], [-1, 2, 0], [1, 2, 0]], float)
    sk = Skeleton(c, [-1, 0, 0, 1, 2], names=("hips", "l", "r", "l_end", "r_end"))
    BvhExporter().write(run_result(fox, sk), tmp_path / "s.bvh")
    got = bvhio_joints(tmp_path / "s.bvh")
    assert list(got) == ["hips", "l", "l_end", "r", "r_end"]
    for i, n in enumerate(sk.names):
        np.testing.assert_allclose(got[n][0], c[i], atol=1e-6)
        assert got[n][1] == (sk.names[sk.parents[i]] if sk.parents[i] >= 0 else None)


def test_several_roots_get_one_extra_root(tmp_path, fox):
    sk = Skeleton(np.array([[0, 0, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]], float), [-1, 0, -1, 2])
    BvhExporter().write(run_result(fox, sk), tmp_path / "s.bvh")
    got = bvhio_joints(tmp_path / "s.bvh")
    assert list(got)[0] == "skelframe_root" and got["skelframe_root"][1] is None
    assert got[sk.names[0]][1] == got[sk.names[2]][1] == "skelframe_root"
    np.testing.assert_allclose(np.array([got[n][0] for n in sk.names]), sk.joints, atol=1e-6)
    frames, _, rows = motion((tmp_path / "s.bvh").read_text())
    assert len(rows[0]) == 3 + 3 * 5


@pytest.mark.parametrize("params", [{"scale": -1}, {"up_axis": "X"}, {"fps": 0}, {"scale": True}])
def test_bad_parameters_fail_clearly(params):
    with pytest.raises(ConfigError):
        BvhExporter(**params).validate()


def test_failed_write_leaves_no_partial_file(tmp_path, fox_result, monkeypatch):
    class DiesHalfway(io.StringIO):
        def __init__(self, path):
            super().__init__()
            self.fh = open(path, "w")

        def write(self, s):
            self.fh.write(s[: len(s) // 2])
            self.fh.flush()
            raise OSError("disk full")

        def __exit__(self, *exc):
            self.fh.close()

    monkeypatch.setattr(export_bvh, "open", lambda path, *a, **k: DiesHalfway(path), raising=False)
    with pytest.raises(OSError, match="disk full"):
        BvhExporter().write(fox_result, tmp_path / "skeleton.bvh")
    assert list(tmp_path.iterdir()) == []


def test_blender_imports_the_bvh(tmp_path, fox_result):
    bpy = pytest.importorskip("bpy")
    sk = fox_result.skeleton
    path = tmp_path / "skeleton.bvh"
    BvhExporter().write(fox_result, path)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert bpy.ops.import_anim.bvh(filepath=str(path)) == {"FINISHED"}
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    assert len(arms) == 1
    arm = arms[0]
    names = bvh_names(sk.names)
    assert sorted(b.name for b in arm.data.bones) == sorted(names)
    # Blender's importer maps Y-up to its Z-up: (x, y, z) -> (x, -z, y)
    expected = convert_points(sk.joints, 1.0, "Y", "Z")
    heads = np.array([list(arm.matrix_world @ arm.data.bones[n].head_local) for n in names])
    np.testing.assert_allclose(heads, expected, atol=1e-4 * fox_result.mesh.scale)
    for i, n in enumerate(names):
        p = arm.data.bones[n].parent
        assert (p.name if p else None) == (names[sk.parents[i]] if sk.parents[i] >= 0 else None)


def end_site_offsets_in(text: str) -> dict:
    """leaf joint name -> its End Site OFFSET (3,), read from a BVH text."""
    out, current, in_end = {}, None, False
    for ln in text.split("MOTION")[0].splitlines():
        t = ln.split()
        if t[:1] in (["ROOT"], ["JOINT"]):
            current = t[1]
        elif t[:2] == ["End", "Site"]:
            in_end = True
        elif t[:1] == ["OFFSET"] and in_end:
            out[current] = np.array([float(x) for x in t[1:4]])
            in_end = False
    return out


@pytest.mark.parametrize("scale", [1.0, 1e-3, 1e-4, 1e-6])
def test_end_sites_survive_blender_in_small_units(tmp_path, fox_result, scale):
    """The fox written at 1e-4 of its size has leaf bones 0.0013 to 0.0024 units long:
    a quarter of that fell under Blender's 0.001, and Blender made each leaf a bone 0.1 long
    pointing up. Every End Site is now at least END_SITE_MIN, still along the leaf's bone."""
    sk = fox_result.skeleton
    BvhExporter(scale=scale).write(fox_result, tmp_path / "s.bvh")
    ends = end_site_offsets_in((tmp_path / "s.bvh").read_text())
    names = bvh_names(sk.names)
    assert sorted(ends) == sorted(names[i] for i in sk.leaves)
    c = convert_points(sk.joints, scale, "Y", "Y")     # the file's coordinates
    for leaf in sk.leaves:
        off = ends[names[leaf]]
        bone = c[leaf] - c[sk.parents[leaf]]
        length, bone_length = np.linalg.norm(off), np.linalg.norm(bone)
        assert length > 2 * BLENDER_ZERO_LENGTH * (1 - 1e-9), (names[leaf], length)
        assert length == pytest.approx(max(END_SITE_FRACTION * bone_length, END_SITE_MIN), rel=1e-12)
        np.testing.assert_allclose(off / length, bone / bone_length, atol=1e-12)   # along the bone
        if END_SITE_FRACTION * bone_length >= END_SITE_MIN:   # ordinary units: as before, exactly
            np.testing.assert_array_equal(off, END_SITE_FRACTION * bone)
    if scale == 1.0:
        assert all(np.linalg.norm(o) > 1 for o in ends.values())   # the fox's own units: untouched


def test_end_site_minimum_holds_for_a_single_joint_and_zero_length_bones():
    tiny = np.array([[0, 0, 0], [0, 1e-5, 0], [0, 1e-5, 0]], float)
    end = end_site_offsets(tiny, np.array([-1, 0, 1]))
    np.testing.assert_allclose(end[2], [0, END_SITE_MIN, 0])   # borrowed from the 0 -> 1 bone
    single = end_site_offsets(np.zeros((1, 3)), [-1])
    assert np.linalg.norm(single[0]) >= END_SITE_MIN


def test_blender_keeps_leaf_bones_short_in_small_units(tmp_path, fox_result):
    """Blender's importer lengthened every leaf bone whose End Site was within 0.001 units to
    0.1 units, pointing up. Imported at 1e-4 of the fox's size, each leaf bone is its End Site."""
    bpy = pytest.importorskip("bpy", reason="Blender as a Python module (PyPI bpy) is not installed")
    sk = fox_result.skeleton
    scale = 1e-4
    path = tmp_path / "skeleton.bvh"
    BvhExporter(scale=scale).write(fox_result, path)
    ends = end_site_offsets_in(path.read_text())
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert bpy.ops.import_anim.bvh(filepath=str(path)) == {"FINISHED"}
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    assert len(arms) == 1
    bones = arms[0].data.bones
    names = bvh_names(sk.names)
    for leaf in sk.leaves:
        n = names[leaf]
        incoming = scale * np.linalg.norm(sk.joints[leaf] - sk.joints[sk.parents[leaf]])
        got = bones[n].length
        assert got == pytest.approx(np.linalg.norm(ends[n]), rel=1e-3), n   # the End Site, not 0.1
        assert got <= max(incoming, END_SITE_MIN) * 1.001, (n, got, incoming)
