"""The dexplore-train flag an error message tells the user to pass is one dexplore-train takes
(the task's flags have no --env. prefix)."""

from __future__ import annotations

import re

import pytest

from dexplore.assets.meshes import MeshError, load_mesh
from dexplore.cli.train import parse_args
from dexplore.data.corpus import load_corpus
from dexplore.data.processing import mirror
from dexplore.env.config import EnvConfigError
from dexplore.env.handedness import match_hand_side


def _flag_values(message: str) -> list[list[str]]:
    """Every '--flag [value]' the message names, as command-line words."""
    return [m.split() for m in re.findall(r"--[a-z][\w.-]*(?: (?:fill|hull))?", message)]


def test_the_mirror_flag_named_by_the_side_error_parses():
    ref = mirror(load_corpus().get("box_000"))
    with pytest.raises(EnvConfigError) as e:
        match_hand_side([ref], "right", mirror_references=False)
    flags = _flag_values(str(e.value))
    assert flags
    for words in flags:
        cfg, _ = parse_args(["--preset", "quickstart", *words])
        assert cfg.env.mirror_references


def test_the_repair_flags_named_by_the_watertight_error_parse(tmp_path):
    sheet = tmp_path / "sheet.obj"
    sheet.write_text("v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0.05 0.05 0.01\nf 1 2 3\nf 2 4 3\n")
    with pytest.raises(MeshError) as e:
        load_mesh(sheet)
    flags = _flag_values(str(e.value))
    assert len(flags) == 2
    assert sorted(parse_args(["--preset", "quickstart", *w])[0].env.object_mesh_repair for w in flags) == ["fill", "hull"]
