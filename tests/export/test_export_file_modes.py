"""Exported code files get the mode a plain open gives (the umask), not mkstemp's 0600."""

import os
import stat

import pytest

from rdht.cli import main
from rdht.control.controller import TorqueController
from rdht.model.plant import PlantModel


@pytest.fixture
def ctl_json(tmp_path):
    path = tmp_path / "ctl.json"
    TorqueController.design(PlantModel.from_table1(150), 25.0, 0.7071, dt=1e-3).save(path)
    return path


@pytest.mark.parametrize("target", ["c", "st"])
def test_exported_files_have_the_mode_a_plain_open_gives(tmp_path, ctl_json, target):
    """mkstemp creates 0600 files: generated code for a firmware or PLC project must be readable
    by the rest of the team (and the build) like every other file the tool writes."""
    old = os.umask(0o022)
    try:
        assert main(["export", str(ctl_json), "--target", target, "--out", str(tmp_path / "out")]) == 0
    finally:
        os.umask(old)
    files = sorted((tmp_path / "out").iterdir())
    assert files
    for f in files:
        assert stat.S_IMODE(f.stat().st_mode) == 0o644, f
