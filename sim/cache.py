"""Where generated assets live, content digests, and atomic file writes: the one place for them.

Standard library only, so that every package (the segmenters' library and lang included) uses
these without pulling in the simulator.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def cache_dir() -> Path:
    """The project's cache folder: $SEARCH_POLICY_CACHE, else ~/.cache/search-policy."""
    root = os.environ.get("SEARCH_POLICY_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "search-policy")
    path = Path(root).expanduser()
    path.mkdir(parents=True, exist_ok=True)
    return path


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see either the old file or the whole new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix, so writers that go by it still do) for a writer
    that wants a file name (``savefig``, ``np.savez``, ``torch.save``); renamed onto ``path`` when
    the block ends, removed if it raises."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def file_digest(path: str | os.PathLike) -> str:
    """sha1 (hex) of a file's content."""
    h = hashlib.sha1()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def folder_digest(path: str | os.PathLike) -> str:
    """sha1 (hex) of every file under ``path``: relative names, sizes and contents, in sorted order."""
    root = Path(path)
    h = hashlib.sha1()
    for f in sorted(p for p in root.rglob("*") if p.is_file()):
        h.update(f"{f.relative_to(root).as_posix()}\0{f.stat().st_size}\0".encode())
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()


def insert_between_markers(path: str | os.PathLike, text: str, begin: str, end: str, title: str = "") -> None:
    """Replace what lies between the ``begin`` and ``end`` marker lines of ``path`` with ``text``
    (appended when the markers are missing; a new file starts with ``title``); written atomically."""
    path = Path(path)
    old = path.read_text() if path.is_file() else (f"{title}\n" if title else "")
    block = f"{begin}\n{text.rstrip()}\n{end}"
    if begin in old and end in old:
        head, rest = old.split(begin, 1)
        new = head + block + rest.split(end, 1)[1]
    else:
        new = (old.rstrip() + "\n\n" if old else "") + block + "\n"
    atomic_write_text(path, new)
