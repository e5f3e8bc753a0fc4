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
    """The ``skeleton.json`` document of a :class:`~skelframe.pipeline.RunResult`."""
    sk = result.skeleton
    ep = result.endpoints
    mesh = result.mesh
    work = result.work_mesh
    doc = {
        "schema": SCHEMA,
        "version": VERSION,
        "skelframe": skelframe.__version__,
        "joints": [
            {"name": sk.names[i], "parent": int(sk.parents[i]),
             "position": [float(x) for x in sk.joints[i]], "label": sk.labels[i]}
            for i in range(sk.n_joints)
        ],
        "template": sk.template,
        "config": result.config,
        "timings": result.timings,
        "mesh": {"path": mesh.path, "vertices": mesh.n_vertices, "faces": mesh.n_faces},
        "endpoints": {
            "head": int(ep.head),
            "vertices": [int(v) for v in ep.vertices],
            "positions": [[float(x) for x in work.vertices[v]] for v in ep.vertices],
            "head_position": [float(x) for x in work.vertices[ep.head]],
            "method": ep.method,
            "info": ep.info,
        },
        "graph": result.graph.info,
        "field": {"name": result.field.name, "info": result.field.info},
        "repair": result.info.get("repair", {}),
        "dropped_endpoints": result.info.get("dropped_endpoints", []),
        "skeleton_info": sk.info,
    }
    if "template" in result.info:
        doc["template_decision"] = result.info["template"]
    if work is not mesh:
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
