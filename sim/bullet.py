"""A PyBullet client (DIRECT mode) that connects and closes quietly.

PyBullet's C code prints "pybullet build time: ..." on import and "argv[0]=" on every connect,
straight to file descriptor 1, which breaks progress bars; both are swallowed here.
"""

from __future__ import annotations

import contextlib
import os
import sys



def _flush_c_stdio() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


@contextlib.contextmanager
def silenced_stdout():
    """Send file descriptor 1 to /dev/null for the block (C-level prints included)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError, AttributeError):  # no real stdout (e.g. captured): nothing to silence
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            yield
            _flush_c_stdio()  # C-level prints still buffered go to /dev/null too
    finally:
        os.dup2(saved, 1)
        os.close(saved)


with silenced_stdout():
    from pybullet_utils import bullet_client


class QuietClient(bullet_client.BulletClient):
    def __init__(self, *args, **kwargs) -> None:
        with silenced_stdout():
            super().__init__(*args, **kwargs)

    def __del__(self) -> None:
        try:
            super().__del__()
        except (TypeError, AttributeError):  # pybullet already torn down at interpreter exit
            pass


def new_client() -> QuietClient:
    with silenced_stdout():
        import pybullet as pb

    return QuietClient(connection_mode=pb.DIRECT)
