"""The two files every evaluation analysis writes: its result as JSON and its table as text."""

from __future__ import annotations

import json
from pathlib import Path


def write_report(out_dir: Path, stem: str, result: dict, text: str) -> tuple[Path, Path]:
    """Write ``<out_dir>/<stem>.json`` (``result``, indented) and ``<out_dir>/<stem>.txt``
    (``text`` and a newline), creating ``out_dir``; returns both paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    js, txt = out_dir / f"{stem}.json", out_dir / f"{stem}.txt"
    js.write_text(json.dumps(result, indent=1))
    txt.write_text(text + "\n")
    return js, txt
