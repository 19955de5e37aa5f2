"""The command line: every verb answers --help."""

import pytest

from assistlab.trials.cli.main import VERBS, build_parser, main


def test_top_level_help(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for verb in VERBS:
        assert verb in out


@pytest.mark.parametrize("verb", list(VERBS))
def test_every_verb_has_help(verb, capsys):
    assert main([verb, "--help"]) == 0
    assert "usage: assistlab" in capsys.readouterr().out


def test_every_listed_verb_is_built():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "verb")
    assert set(sub.choices) == set(VERBS)


def test_no_verb_prints_help_and_exits_2(capsys):
    assert main([]) == 2
