"""Every subcommand of ``replicate`` answers ``--help`` with a description of what it does
(its parser's ``description``, not only the one-line ``help`` of the command list)."""

from __future__ import annotations

import argparse

import pytest
from helpers import replicate

from replicate.cli import parser


def subcommands() -> dict[str, argparse.ArgumentParser]:
    (action,) = (a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_the_subcommands_are_the_documented_ones():
    assert set(subcommands()) == {"run", "list", "analyze", "plot", "report", "sweep", "study"}


@pytest.mark.parametrize("name", sorted(subcommands()))
def test_every_subcommand_has_a_help_description(name):
    description = subcommands()[name].description
    assert description and len(description.split()) >= 8, name
    result = replicate(name, "--help")
    assert result.returncode == 0 and not result.stderr, result.stderr
    usage, text = result.stdout.split("\n\n", 2)[:2]
    assert usage.startswith(f"usage: replicate {name}")
    assert " ".join(text.split()) == " ".join(description.split())
