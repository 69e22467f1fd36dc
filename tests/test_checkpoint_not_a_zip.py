"""A file that is not a checkpoint (text, or a checkpoint cut off mid-file) is named as such,
not with torch's advice to retry with weights_only=False."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from dexplore.learn.checkpoint import load_checkpoint
from dexplore.learn.errors import CheckpointError


def test_text_and_cut_off_files_are_not_checkpoints(tmp_path: Path):
    text = tmp_path / "notes.pt"
    text.write_text("garbage\n")
    whole = tmp_path / "whole.pt"
    torch.save({"w": torch.zeros(1000)}, whole)
    assert load_checkpoint(whole)["w"].shape == (1000,)
    cut = tmp_path / "cut.pt"
    cut.write_bytes(whole.read_bytes()[:2000])
    for path in (text, cut):
        with pytest.raises(CheckpointError) as e:
            load_checkpoint(path)
        message = str(e.value)
        assert message.startswith(f"{path}: not a checkpoint (torch.save writes a zip archive")
        assert "weights_only" not in message and "\n" not in message
