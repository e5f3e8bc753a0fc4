"""skelframe's stage contract on this package's own stages: what a studio's CI runs.

``skelframe.testing`` ships the checks every skelframe stage passes (parameters round trip,
output types and shapes, determinism, nonsense parameters, clear errors on bad input).
"""
import csv

import pytest

from skelframe.errors import ConfigError
from skelframe.testing import parametrize_with_checks, quadruped_inputs

from skelframe_studio.bird import BirdTemplate
from skelframe_studio.csv_exporter import JointsCsvExporter


@parametrize_with_checks([BirdTemplate, JointsCsvExporter])
def test_contract(stage, check):
    check(stage)


@pytest.mark.parametrize("delimiter", ['"', "\n", "\r", ";;", ""])
def test_csv_delimiter_is_one_character_a_reader_can_split_on(delimiter):
    with pytest.raises(ConfigError, match="delimiter"):
        JointsCsvExporter(delimiter=delimiter).validate()


def test_csv_reads_back_with_its_delimiter(tmp_path):
    result = quadruped_inputs()
    JointsCsvExporter(delimiter=";").write(result, tmp_path / "joints.csv")
    with open(tmp_path / "joints.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh, delimiter=";"))
    assert rows[0] == ["name", "parent", "label", "x", "y", "z"]
    assert [r[0] for r in rows[1:]] == list(result.skeleton.names)
    assert [float(x) for x in rows[1][3:]] == result.skeleton.joints[0].tolist()
