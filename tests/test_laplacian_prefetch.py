"""The Laplacian built in a background thread (laplacian.prefetch) changes no result."""
import numpy as np
import pytest

from skelframe.artifacts import Mesh
from skelframe.pipeline import Pipeline
from skelframe_plugins.lib import laplacian as lap


@pytest.fixture
def always_prefetch(monkeypatch):
    monkeypatch.setattr(lap, "PREFETCH_FACES", 0)


def _same_matrix(A, B):
    A, B = A.tocsr(), B.tocsr()
    A.sort_indices(), B.sort_indices()
    return (np.array_equal(A.indptr, B.indptr) and np.array_equal(A.indices, B.indices)
            and np.array_equal(A.data, B.data))


@pytest.mark.parametrize("kind", ["intrinsic", "cotangent"])
def test_a_prefetched_laplacian_is_the_same_matrix(fox, always_prefetch, kind):
    plain = lap.laplacian(fox, kind)
    store: dict = {}
    lap.prefetch(fox, kind, store=store)
    assert ("laplacian-pending", kind) in store      # really started in the background
    L = lap.laplacian(fox, kind, store)
    assert _same_matrix(L, plain)
    assert lap.laplacian_source(fox, kind, store) == ("skelframe" if kind == "intrinsic" else "cotangent")
    assert ("laplacian-pending", kind) not in store


def test_small_meshes_are_not_prefetched(fox):
    assert fox.n_faces < lap.PREFETCH_FACES
    store: dict = {}
    lap.prefetch(fox, "intrinsic", store=store)
    assert store == {}


def test_a_mesh_the_thread_cannot_take_falls_back_in_the_callers_thread(always_prefetch):
    # an edge with three faces: the numpy construction declines, robust-laplacian builds it
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1.0]])
    F = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4]])
    mesh = Mesh(V, F)
    store: dict = {}
    lap.prefetch(mesh, "intrinsic", store=store)
    L = lap.laplacian(mesh, "intrinsic", store)
    assert lap.laplacian_source(mesh, "intrinsic", store) == "robust-laplacian"
    assert L.shape == (5, 5)


def test_the_pipeline_gives_the_same_skeleton_with_and_without_it(fox, monkeypatch):
    config = {"template": {"name": "none"}, "export": {"formats": ["json"]}}
    runs = []
    for threshold in (10**12, 0):
        monkeypatch.setattr(lap, "PREFETCH_FACES", threshold)
        res = Pipeline(config).run(Mesh(fox.vertices, fox.faces), 148)
        runs.append((res.skeleton.joints.copy(), res.field.values.copy()))
    assert np.array_equal(runs[0][0], runs[1][0])
    assert np.array_equal(runs[0][1], runs[1][1])


def test_a_repaired_mesh_drops_the_start_made_on_the_input(load_shared, monkeypatch):
    # one unreferenced vertex: the auto repair cleans it, so the input's prefetch is wasted
    from skelframe.context import RunContext

    monkeypatch.setattr(lap, "PREFETCH_FACES", 0)
    seen = []
    forget = RunContext.forget

    def spy(self, owner):
        seen.append((owner, ("laplacian-pending", "intrinsic") in self.store(owner)))
        forget(self, owner)
        assert owner not in self._data

    monkeypatch.setattr(RunContext, "forget", spy)
    horse, _ = load_shared("homer")
    mesh = Mesh(np.vstack([horse.vertices, [[9.0, 9.0, 9.0]]]), horse.faces)
    res = Pipeline({"template": {"name": "none"}, "export": {"formats": ["json"]}}).run(mesh, 3026)
    assert res.work_mesh is not mesh
    assert seen == [(mesh, True)]                # started on the input, then let go


def test_runs_share_nothing(fox):
    # two runs of one mesh object: the second starts cold, from the same state as the first
    from skelframe.context import RunContext

    config = {"template": {"name": "none"}, "export": {"formats": ["json"]}}
    a = Pipeline(config).run(fox, 148)
    b = Pipeline(config).run(fox, 148)
    assert a.field.info["solve_reused"] is b.field.info["solve_reused"] is True   # within a run
    assert np.array_equal(a.skeleton.joints, b.skeleton.joints)
    ctx = RunContext()
    assert lap.recall_solution(ctx.store(fox), "intrinsic", "auto", a.endpoints.all_vertices,
                               a.endpoints.all_values) is None
