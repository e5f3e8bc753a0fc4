"""Exporter ``joints-csv``: one row per joint, for spreadsheets and quick scripts."""
import csv

from skelframe.atomic import atomic_path
from skelframe.stages import Exporter


class JointsCsvExporter(Exporter):
    """joints.csv: name, parent, label and position of every joint."""

    name = "joints-csv"
    filename = "joints.csv"
    default = False          # only written when asked for with --export

    def __init__(self, delimiter=","):
        self.delimiter = delimiter

    def validate(self):
        # a quote or a line break as delimiter would write rows no CSV reader splits back
        self._check(isinstance(self.delimiter, str) and len(self.delimiter) == 1
                    and self.delimiter not in '"\r\n', "delimiter",
                    "a single character other than a quote or a line break")

    def write(self, result, path):
        sk = result.skeleton
        with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh, delimiter=self.delimiter)
            w.writerow(["name", "parent", "label", "x", "y", "z"])
            for i in range(sk.n_joints):
                parent = sk.names[sk.parents[i]] if sk.parents[i] >= 0 else ""
                w.writerow([sk.names[i], parent, sk.labels[i], *(repr(float(x)) for x in sk.joints[i])])
