"""Calling a command's ``main`` in-process the way the shell sees it."""

from __future__ import annotations


def exit_code(main, argv) -> int:
    """``main(argv)``'s exit status: its return value, or the code of the SystemExit it raised (bad
    input ends through argparse's error: exit 2, with the usage and the message on stderr)."""
    try:
        return main(argv)
    except SystemExit as e:
        return int(e.code or 0)
