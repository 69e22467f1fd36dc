"""Shared test fixtures: quiet Warp, reference-asset location, GPU marker, a tiny training run's flags."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("WARP_LOG_LEVEL", "warning")

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("DEXPLORE_SHARED", REPO.parent / "shared"))
REFERENCE_ASSETS = SHARED / "reference-assets"

TINY_TRAIN = ["--preset", "quickstart", "--world-count", "4", "--max-sequences", "2", "--eval-max-sequences", "1",
              "--eval-splits", "train", "--runner.no-progress-bar", "--ppo.num-steps-per-env", "8"]
"""`dexplore-train` flags of a CPU run small enough for a test (seconds per iteration)."""


def user_error(err: str, prog: str) -> str:
    """The message of the one line of ``err`` (a command's stderr) that reports a user error as
    ``PROG: error: MESSAGE``; fails unless there is exactly one such line and no traceback."""
    head = f"{prog}: error: "
    lines = [line for line in err.splitlines() if line.startswith(head)]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0][len(head):]


def _cuda_available() -> bool:
    try:
        import warp as wp

        return wp.is_cuda_available()
    except Exception:
        return False


def pytest_collection_modifyitems(config, items):
    if _cuda_available():
        return
    skip = pytest.mark.skip(reason="needs a CUDA device")
    for item in items:
        if item.get_closest_marker("gpu") is not None:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def reference_assets() -> Path:
    """The official robot-hand files in ../shared/reference-assets (skip when absent)."""
    if not REFERENCE_ASSETS.is_dir():
        pytest.skip(f"reference assets not found at {REFERENCE_ASSETS}")
    return REFERENCE_ASSETS
