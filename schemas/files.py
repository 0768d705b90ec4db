"""Files written whole or not at all, on local disk or behind any pyarrow filesystem."""

from __future__ import annotations

import os
import posixpath
import uuid

import pyarrow as pa
import pyarrow.fs as pafs


def write_atomic(
    path: str | os.PathLike[str], data: pa.Buffer | bytes, filesystem: pafs.FileSystem | None = None
) -> None:
    """Write a file so that readers see the old content or the new, never a part.

    A crashed writer must not leave a truncated shard or info.json that looks valid, so on
    local disk the bytes go to a hidden temp file in the same folder (not *.parquet, so a
    glob never picks it up), are fsynced and renamed over the target, and the folder is
    fsynced so the rename survives a power cut. An object store has no rename; its object
    appears whole on close.
    """
    filesystem = filesystem or pafs.LocalFileSystem()
    path = os.fspath(path)
    if isinstance(filesystem, pafs.SubTreeFileSystem):  # a folder of another filesystem
        write_atomic(posixpath.join(filesystem.base_path, path.lstrip("/")), data, filesystem.base_fs)
    elif isinstance(filesystem, pafs.LocalFileSystem):
        _write_local(filesystem, path, data)
    else:
        filesystem.create_dir(posixpath.dirname(path), recursive=True)
        with filesystem.open_output_stream(path) as out:
            out.write(data)


def _write_local(filesystem: pafs.LocalFileSystem, path: str, data: pa.Buffer | bytes) -> None:
    parent = os.path.dirname(os.path.abspath(path))
    filesystem.create_dir(parent, recursive=True)  # its error names the folder in the way
    temp = os.path.join(parent, f".{os.path.basename(path)}.{uuid.uuid4().hex}.tmp")
    try:
        with open(temp, "xb") as out:
            out.write(memoryview(data))
            out.flush()
            os.fsync(out.fileno())
        os.replace(temp, path)
    except BaseException:
        if os.path.exists(temp):
            os.unlink(temp)
        raise
    folder = os.open(parent, os.O_RDONLY)
    try:
        os.fsync(folder)
    finally:
        os.close(folder)
