"""Exporter ``json``: ``skeleton.json``, the run's full record (schema in docs/skeleton-json.md)."""
from __future__ import annotations

import json

import skelframe
from skelframe import hookimpl
from skelframe.atomic import atomic_path
from skelframe.jsonable import to_jsonable
from skelframe.stages import Exporter

SCHEMA = "skelframe.skeleton"
VERSION = 1


def skeleton_document(result) -> dict:
    """The ``skeleton.json`` document of a :class:`~skelframe.pipeline.RunResult`.

    ``made_by`` says what produced the result: ``"run"`` (the pipeline) or ``"skin"``
    (``skelframe skin``: a skeleton read from a file and bound to the mesh, recorded under
    ``source_skeleton``). The members of the stages that did not run (``endpoints``, ``graph``,
    ``field``, ``repair``, ``dropped_endpoints``, when the result's ``endpoints``, ``graph``,
    ``field`` or ``work_mesh`` is ``None``) are left out rather than filled with stand-ins.
    """
    sk = result.skeleton
    ep = result.endpoints
    mesh = result.mesh
    work = result.work_mesh
    source = result.info.get("source_skeleton")
    deforms = sk.info.get("deforms") if isinstance(sk.info, dict) else None
    joints = []
    for i in range(sk.n_joints):
        joint = {"name": sk.names[i], "parent": int(sk.parents[i]),
                 "position": [float(x) for x in sk.joints[i]], "label": sk.labels[i]}
        if deforms is not None:       # so that skelframe skin reads the flags back
            joint["deforms"] = bool(deforms[i])
        joints.append(joint)
    doc = {
        "schema": SCHEMA,
        "version": VERSION,
        "skelframe": skelframe.__version__,
        "made_by": "skin" if source is not None else "run",
        "joints": joints,
        "template": sk.template,
        "config": result.config,
        "timings": result.timings,
        "mesh": {"path": mesh.path, "vertices": mesh.n_vertices, "faces": mesh.n_faces},
    }
    if source is not None:
        doc["source_skeleton"] = source
    if "head" in result.info:         # the head stage ran: --head auto, or an "auto" up axis
        doc["head"] = result.info["head"]
    if ep is not None:
        on = work if work is not None else mesh
        doc["endpoints"] = {
            "head": int(ep.head),
            "vertices": [int(v) for v in ep.vertices],
            "positions": [[float(x) for x in on.vertices[v]] for v in ep.vertices],
            "head_position": [float(x) for x in on.vertices[ep.head]],
            "method": ep.method,
            "info": ep.info,
        }
    if result.graph is not None:
        doc["graph"] = result.graph.info
    if result.field is not None:
        doc["field"] = {"name": result.field.name, "info": result.field.info}
    if work is not None or "repair" in result.info:
        doc["repair"] = result.info.get("repair", {})
    if ep is not None or "dropped_endpoints" in result.info:
        doc["dropped_endpoints"] = result.info.get("dropped_endpoints", [])
    if "skinning" in result.info:
        doc["skinning"] = result.info["skinning"]
    doc["skeleton_info"] = sk.info
    if "template" in result.info:
        doc["template_decision"] = result.info["template"]
    if work is not None and work is not mesh:
        doc["work_mesh"] = {"vertices": work.n_vertices, "faces": work.n_faces,
                            "note": "endpoint ids refer to this repaired proxy, positions to both"}
    return to_jsonable(doc)


class JsonExporter(Exporter):
    """skeleton.json: joints, hierarchy, labels, the config that ran, timings and evidence."""

    name = "json"
    filename = "skeleton.json"
    default = True

    def __init__(self, indent: int = 1):
        self.indent = indent

    def validate(self):
        self._check(isinstance(self.indent, int) and 0 <= self.indent <= 8, "indent", "an integer 0-8")

    def write(self, result, path):
        text = json.dumps(skeleton_document(result), indent=self.indent, allow_nan=False)
        with atomic_path(path) as tmp:
            tmp.write_text(text + "\n", encoding="utf-8")


@hookimpl
def register_exporters(register):
    register(JsonExporter)
