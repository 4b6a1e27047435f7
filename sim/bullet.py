"""A PyBullet client (DIRECT mode) that closes quietly, even when Python is shutting down."""

from __future__ import annotations

from pybullet_utils import bullet_client


class QuietClient(bullet_client.BulletClient):
    def __del__(self) -> None:
        try:
            super().__del__()
        except (TypeError, AttributeError):  # pybullet already torn down at interpreter exit
            pass


def new_client() -> QuietClient:
    import pybullet as pb

    return QuietClient(connection_mode=pb.DIRECT)
