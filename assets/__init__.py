"""Data files shipped with dexplore: hand models (``hands/``), object hulls
(``objects/``) and the bundled synthetic MoCap corpus (``corpus/``).

Import ``dexplore_assets.ROOT`` for the folder; the code that reads it lives in
``dexplore.assets`` and ``dexplore.data``."""

from pathlib import Path

ROOT = Path(__file__).resolve().parent
"""Folder holding the bundled asset files."""

__all__ = ["ROOT"]
