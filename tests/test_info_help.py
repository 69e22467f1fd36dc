"""dexplore-info --help gives its whole one-sentence description (its docstring spans two lines)."""

from __future__ import annotations

import pytest

from dexplore.cli import info as info_cli


def test_help_description_is_the_whole_sentence(capsys):
    with pytest.raises(SystemExit):
        info_cli.main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "summary tables of the bundled (or a given) corpus, the object library and the robot hands." in out
