"""The shipped segmenters' identities. They key every mask index and every run folder
(config.json's segmenter_identity), so editing a shipped parameter, weights or scorer file, even
its recorded command, orphans every cache and refuses every run folder made before. A change here
must be deliberate: rebuild the indexes, rerun the runs, and update these digests."""

from __future__ import annotations

import pytest

SHIPPED = {
    "hsv": {"params_digest": "ef86dc23f06d"},
    "fastsam": {"weights_sha1": "e69e8ab71e4e", "scorer_sha1": "2d1dd32c0724"},
    "grounded": {"weights_sha1": "1fb0d8c62f4e"},
}


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_files_keep_the_identity_runs_were_made_with(name):
    from segmenters.registry import from_spec

    ident = from_spec(name).identity()
    assert {k: ident[k] for k in SHIPPED[name]} == SHIPPED[name]
