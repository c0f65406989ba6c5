"""Our files: named arrays plus JSON metadata in one `.npz`, never pickles, written atomically.

Every file carries `metadata.json` with a `format` name, a `format_version`, a `kind`
(`dataset`, `checkpoint`, `controller`, ...) and a SHA-256 of its arrays, so that a file that
is not ours, one of another kind, or one that was truncated or corrupted is refused with a
one-line error.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ._errors import NeuroAnimatorError

FORMAT = "neuroanimator"
FORMAT_VERSION = 1
_META = "__metadata__"


def digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for key in sorted(arrays):
        a = np.ascontiguousarray(arrays[key])
        h.update(key.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


@contextlib.contextmanager
def atomic_path(path: str | Path, *, suffix: str = "") -> Iterator[Path]:
    """A temporary file beside `path` (named `<name>.tmp-<pid>-*<suffix>`, after the process
    that writes it) for the block to write; renamed over `path` when the block ends, removed
    when it raises, so that a reader sees the old file or the new, never half of one."""
    path = Path(path)
    tmp = None
    try:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f"{path.name}.tmp-{os.getpid()}-", suffix=suffix)
        except (FileExistsError, NotADirectoryError):
            raise NeuroAnimatorError(f"cannot write {path}: a file is in the way of its folder") from None
        except PermissionError:
            raise NeuroAnimatorError(f"cannot write {path}: permission denied") from None
        os.close(fd)
        if path.is_dir():
            raise NeuroAnimatorError(f"cannot write {path}: it is a folder")
        yield Path(tmp)
        os.replace(tmp, path)
    except OSError as e:  # a full disk, a quota: the earlier file, if any, is left as it was
        raise NeuroAnimatorError(f"cannot write {path}: {e.strerror or e}") from e
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write `data` to `path` so that a reader sees the old file or the new, never half of one."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def _running(pid: int) -> bool:
    """Whether process `pid` still runs (a zombie, killed and not yet reaped, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def remove_stale_temporaries(path: str | Path) -> list[Path]:
    """Remove the temporary files that writes of `path` left when their process was killed
    between creating them and renaming them into place; returns what was removed. A
    temporary file of another process that still runs is in flight and is left alone, so
    that two processes writing one path never delete each other's write."""
    path = Path(path)
    stale = []
    for p in sorted(path.parent.glob(path.name + ".tmp-*")) if path.parent.is_dir() else []:
        writer = p.name[len(path.name) + len(".tmp-"):].split("-", 1)[0]
        if writer.isdigit() and int(writer) != os.getpid() and _running(int(writer)):
            continue
        p.unlink(missing_ok=True)
        stale.append(p)
    return stale


def save(path: str | Path, kind: str, arrays: dict[str, np.ndarray], metadata: dict) -> None:
    """Save named arrays and JSON metadata atomically as one `.npz`."""
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    for k, v in arrays.items():
        if v.dtype == object:
            raise TypeError(f"array {k!r} has dtype object; only numeric arrays are stored")
    meta = {"format": FORMAT, "format_version": FORMAT_VERSION, "kind": kind, **metadata}
    meta["arrays_sha256"] = digest(arrays)
    buffer = io.BytesIO()
    np.savez(buffer, allow_pickle=False, **arrays, **{_META: np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)})
    atomic_write_bytes(path, buffer.getvalue())


def load(path: str | Path, kind: str) -> tuple[dict[str, np.ndarray], dict]:
    """Load a file written by `save`, checking that it is ours, of `kind`, and intact."""
    path = Path(path)
    if not path.is_file():
        raise NeuroAnimatorError(f"{kind} file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            if _META not in z.files:
                raise NeuroAnimatorError(f"{path} is not a neuroanimator file (no metadata)")
            arrays = {k: z[k] for k in z.files if k != _META}
            meta = json.loads(z[_META].tobytes().decode())
    except NeuroAnimatorError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, json.JSONDecodeError, UnicodeDecodeError) as e:
        if not zipfile.is_zipfile(path):
            raise NeuroAnimatorError(f"{path} is not a neuroanimator file, or it is truncated") from e
        raise NeuroAnimatorError(f"{path} is corrupted: {e}") from e
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise NeuroAnimatorError(f"{path} is not a neuroanimator file")
    if meta.get("format_version") != FORMAT_VERSION:
        raise NeuroAnimatorError(
            f"{path} has format version {meta.get('format_version')}, this neuroanimator reads {FORMAT_VERSION}"
        )
    if meta.get("kind") != kind:
        raise NeuroAnimatorError(f"{path} is a {meta.get('kind')} file, expected a {kind}")
    if meta.get("arrays_sha256") != digest(arrays):
        raise NeuroAnimatorError(f"{path} is corrupted: its arrays do not match their checksum")
    return arrays, meta
