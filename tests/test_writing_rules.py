"""The project's writing rules, checked over every tracked text file: experiments are named by
date, card and question, never by a numbered session (no "session" followed by a number, no
ordinal session, no "-sN" suffix on a folder or "sN_" prefix on a file name), and the README
stays a user's page of at most 350 lines (the history lives in docs/research/)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README_MAX_LINES = 350

NUMBERED = re.compile(r"\bsessions?\s*[0-9]+", re.IGNORECASE)
ORDINALS = ("first second third fourth fifth sixth seventh eighth ninth tenth eleventh twelfth "
            "thirteenth fourteenth fifteenth sixteenth seventeenth eighteenth nineteenth twentieth").split()
ORDINAL = re.compile(r"\b(?:" + "|".join(ORDINALS) + r"|twenty-[a-z]+|thirty-[a-z]+)\s+(?:GPU\s+)?sessions?\b",
                     re.IGNORECASE)
# a numbered folder ("h100-2026-12-13-s10/") or a numbered file name ("s11_plot.png", "h100_s9_x.png")
NUMBERED_PATH = re.compile(r"-s[0-9]+(?:/|$|-)|(?:^|/)(?:h[12]00_)?s[0-9]+_")


def tracked_files() -> list[str]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the tracked files are unknown")
    return [p for p in out.stdout.decode().split("\0") if p]


def text_of(path: Path) -> str | None:
    """The file's text, or None for a binary file (a NUL byte in its first 8 KiB) or one gone."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    if b"\0" in data[:8192]:
        return None
    return data.decode("utf-8", errors="replace")


def numbering_in(name: str, text: str) -> list[str]:
    """'name:line: text' for every line of text that numbers a session."""
    found = []
    for i, line in enumerate(text.splitlines(), 1):
        if NUMBERED.search(line) or ORDINAL.search(line):
            found.append(f"{name}:{i}: {line.strip()[:160]}")
    return found


def test_the_patterns_catch_what_they_are_for():
    # the checks themselves: each catches its case and leaves the legitimate look-alikes alone
    # (the examples are assembled, so that this file passes its own scan)
    s = "sess" + "ion"
    assert numbering_in("x.md", f"as in {s.title()} 22's run\nok") == [f"x.md:1: as in {s.title()} 22's run"]
    assert numbering_in("x.md", f"{s}s 9-10") and numbering_in("x.md", f"the twenty-first {s}")
    assert numbering_in("x.md", f"the third GPU {s}")
    assert not numbering_in("x.md", "start_new_session=True; a session of 30 minutes; seed 1")
    assert NUMBERED_PATH.search("experiments/results/h100-2026-12-13-s10/README.md")
    assert NUMBERED_PATH.search("experiments/results/cpu-2026-12-13-s20-sim-to-sim/x.csv")
    assert NUMBERED_PATH.search("docs/s22_pooled_vs_time.png") and NUMBERED_PATH.search("docs/h100_s9_x.png")
    assert not NUMBERED_PATH.search("experiments/results/h100-2026-12-14-rse-to-1680s/rse_it5_s1_1680/train.csv")
    assert not NUMBERED_PATH.search("experiments/results/h200-2026-12-14-rse-to-1260s/norse_s2/train.log")


def test_no_session_numbering_in_any_tracked_text_file():
    found = []
    for name in tracked_files():
        text = text_of(REPO / name)
        if text is not None:
            found += numbering_in(name, text)
    assert not found, "session numbering (name experiments by date, card and question):\n" + "\n".join(found)


def test_no_numbered_folder_or_file_names():
    found = [name for name in tracked_files() if NUMBERED_PATH.search(name)]
    assert not found, "numbered paths (name them by date, card and question):\n" + "\n".join(found)


def test_readme_is_a_users_page():
    n = len((REPO / "README.md").read_text().splitlines())
    assert n <= README_MAX_LINES, f"README.md:{n}: {n} lines, over {README_MAX_LINES} (move history to docs/research/)"
