"""sim.cache: the one place for the cache folder, content digests and atomic writes."""

from __future__ import annotations

import hashlib

import pytest

from sim.cache import atomic_path, atomic_write_text, cache_dir, file_digest, folder_digest


def test_cache_dir_is_the_environment_variable_or_the_home_default(tmp_path, monkeypatch):
    monkeypatch.setenv("SEARCH_POLICY_CACHE", str(tmp_path / "c"))
    assert cache_dir() == tmp_path / "c" and (tmp_path / "c").is_dir()
    from lang.build import default_cache_dir

    assert default_cache_dir() == cache_dir()  # lang reads the same folder, from the same function


def test_digests_follow_content_names_and_sizes(tmp_path):
    f = tmp_path / "a.bin"
    f.write_bytes(b"hello")
    assert file_digest(f) == hashlib.sha1(b"hello").hexdigest()
    d = tmp_path / "d"
    (d / "sub").mkdir(parents=True)
    (d / "x.txt").write_text("1")
    (d / "sub" / "y.txt").write_text("2")
    first = folder_digest(d)
    (d / "sub" / "y.txt").write_text("3")
    assert folder_digest(d) != first
    (d / "sub" / "y.txt").write_text("2")
    assert folder_digest(d) == first
    (d / "sub" / "y.txt").rename(d / "sub" / "z.txt")
    assert folder_digest(d) != first  # names count


def test_atomic_path_renames_on_success_and_leaves_the_old_file_on_failure(tmp_path):
    out = tmp_path / "chart.png"
    atomic_write_text(out, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(out) as tmp:
            assert tmp.suffix == ".png" and tmp.parent == out.parent
            tmp.write_text("half")
            raise RuntimeError("the writer died")
    assert out.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["chart.png"]
    with atomic_path(out) as tmp:
        tmp.write_text("new")
    assert out.read_text() == "new" and [p.name for p in tmp_path.iterdir()] == ["chart.png"]
