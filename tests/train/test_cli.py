"""The `jaxbt` command line: the demo runs small and prints the tree and its trace summary."""

from __future__ import annotations

import pytest

from train import cli


def test_demo_prints_the_tree_and_a_trace_summary(capsys):
    assert cli.main(["demo", "--worlds", "8", "--ticks", "2"]) == 0
    out = capsys.readouterr().out
    assert "(enemy close?)" in out and "→ fight" in out
    summary = out.split("how those ticks ended:")[1]
    assert "ticked  success  failure  running" in summary
    assert summary.count("\n├── ") + summary.count("\n└── ") >= 7  # Figure 13's children


def test_bad_arguments_are_refused(capsys):
    with pytest.raises(SystemExit):
        cli.main(["demo", "--worlds", "0"])
    assert "--worlds" in capsys.readouterr().err
