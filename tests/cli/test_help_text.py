"""Every command-line option that has a default states it in its help."""

import pytest


@pytest.mark.parametrize("argv", [["chirp"], ["bench", "chirp"], ["reproduce"], ["run"], ["serve-twin"]])
def test_help_states_every_default(argv):
    """Every option that has a default says it in its help (chirp's f0/f1/duration/amplitude/bias/fs,
    bench's hose and seed, reproduce's and run's seed said nothing)."""
    import argparse

    from rdht.cli import build_parser

    parser = build_parser()
    for name in argv:  # walk down to the subcommand's parser
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[name]
    checked = 0
    for action in parser._actions:
        if (
            not action.option_strings
            or action.required
            or action.default in (None, False, argparse.SUPPRESS)
            or isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction))
        ):
            continue
        shown = f"{action.default:g}" if isinstance(action.default, float) else str(action.default)
        assert "(default)" in action.help or f"default {shown}" in action.help, (action.option_strings, action.help)
        checked += 1
    assert checked >= 1
