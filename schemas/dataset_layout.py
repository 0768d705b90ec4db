"""The one owner of a dataset's place on disk or object storage (as LeRobot's dataset
metadata class is): which file is where, whether a dataset is committed, and how its files
are read, listed, checked and written.

```
<root>/meta/info.json        DatasetInfo: settings, counts, the shard list, features (written last)
<root>/meta/robots.parquet   one row per robot (robots_schema)
<root>/data/shard-00000.parquet ...  one row per trial (trial_schema)
```
A dataset is committed once meta/info.json exists, and readers trust its shard list, never
a glob: a shard is part of a dataset only once info.json names it. Datasets written before
meta/stats.json was dropped still hold one; nothing reads it. Every access goes through a
pyarrow `FileSystem` and a base path inside it, so the same code serves local disk, a
`file://` or `s3://` URI, or a `SubTreeFileSystem`.
"""

from __future__ import annotations

import hashlib
import os
import posixpath
from collections.abc import Sequence
from dataclasses import dataclass

import pyarrow as pa
import pyarrow.fs as pafs
import pyarrow.parquet as pq
from morphid.schemas.dataset_format import parquet_bytes, validate_shard_name
from morphid.schemas.dataset_info import DatasetInfo, ShardInfo
from morphid.schemas.dataset_legacy import columns_to_read, with_derived_columns
from morphid.schemas.files import write_atomic
from pydantic import ValidationError

META_DIR = "meta"
DATA_DIR = "data"
INFO_PATH = f"{META_DIR}/info.json"
ROBOTS_PATH = f"{META_DIR}/robots.parquet"
_HASH_CHUNK_BYTES = 1 << 20


class NotADatasetError(FileNotFoundError):
    """The folder has no meta/info.json, so nothing in it is a committed dataset."""


class ShardIntegrityError(ValueError):
    """A shard listed in info.json is missing, or its bytes are not the ones recorded."""


def shard_path(name: str) -> str:
    """The path of a shard relative to the dataset root; the name is checked first,
    because it may come from an info.json written by someone else."""
    return f"{DATA_DIR}/{validate_shard_name(name)}"


def resolve_path(location: str | os.PathLike[str]) -> tuple[pafs.FileSystem, str]:
    """The filesystem and path of a dataset root or file given as a local path or a URI."""
    text = os.fspath(location)
    if "://" in text:
        filesystem, path = pafs.FileSystem.from_uri(text)
        return filesystem, path.rstrip("/")
    return pafs.LocalFileSystem(), os.path.abspath(text)


def file_sha256(filesystem: pafs.FileSystem, path: str) -> str:
    """Hex sha256 of a file, streamed so a large shard never sits in memory whole."""
    digest = hashlib.sha256()
    with filesystem.open_input_stream(path) as stream:
        while chunk := stream.read(_HASH_CHUNK_BYTES):
            digest.update(chunk)
    return digest.hexdigest()


def read_trials(parquet: pq.ParquetFile, columns: Sequence[str] | None = None) -> pa.Table:
    """A shard's trials (all columns or `columns`) in format 4's columns, whatever format
    the file is of (schemas.dataset_legacy)."""
    table = parquet.read(columns=columns_to_read(columns, parquet.schema_arrow.names))
    return with_derived_columns(table, columns)


@dataclass(frozen=True)
class DatasetLayout:
    """A dataset root: `base` inside `filesystem`. Writers, committer, readers and the
    coordinator all ask this class, so the layout is coded once."""

    filesystem: pafs.FileSystem
    base: str

    @classmethod
    def at(cls, location: str | os.PathLike[str], filesystem: pafs.FileSystem | None = None) -> DatasetLayout:
        """The layout at a local path or URI, or at a path inside `filesystem` when given."""
        if filesystem is None:
            return cls(*resolve_path(location))
        return cls(filesystem, os.fspath(location).rstrip("/"))

    def path(self, relative: str) -> str:
        """A path inside `filesystem` of a file given relative to the root."""
        return posixpath.join(self.base, relative)

    def shard_file(self, name: str) -> str:
        """Where shard `name` lives inside `filesystem`."""
        return self.path(shard_path(name))

    def is_committed(self) -> bool:
        """Whether a dataset was committed here (its info.json exists)."""
        return self.filesystem.get_file_info(self.path(INFO_PATH)).type == pafs.FileType.File

    def read_info(self) -> DatasetInfo:
        """meta/info.json; NotADatasetError when there is none, ValueError when it is invalid."""
        if not self.is_committed():
            raise NotADatasetError(f"{self.base}: not a committed morphid dataset (no {INFO_PATH})")
        with self.filesystem.open_input_stream(self.path(INFO_PATH)) as stream:
            text = stream.read()
        try:
            return DatasetInfo.model_validate_json(text)
        except ValidationError as error:
            raise ValueError(f"{self.path(INFO_PATH)}: invalid info.json: {error}") from None

    def info_sha256(self) -> str:
        """A content id of the dataset: info.json lists every shard's sha256, so its own
        hash names exactly these bytes."""
        return file_sha256(self.filesystem, self.path(INFO_PATH))

    def read_robots(self) -> pa.Table:
        """meta/robots.parquet, one row per robot."""
        return pq.read_table(self.path(ROBOTS_PATH), filesystem=self.filesystem)

    def shard_files(self, info: DatasetInfo) -> list[str]:
        """The files of the shards info.json lists, in its order."""
        return [self.shard_file(s.name) for s in info.shards]

    def open_shard(self, name: str) -> pq.ParquetFile:
        """Shard `name` opened for reading (its schema and footer; close it, e.g. `with`)."""
        return pq.ParquetFile(self.shard_file(name), filesystem=self.filesystem)

    def read_shard(self, name: str, columns: list[str] | None = None) -> pa.Table:
        """One shard's trials (all columns or `columns`); an older format's derived
        columns computed from what the file stores."""
        with self.open_shard(name) as parquet:
            return read_trials(parquet, columns)

    def write_shard(self, name: str, data: pa.Buffer) -> None:
        """Put one shard's Parquet bytes in data/, whole or not at all."""
        write_atomic(self.shard_file(name), data, self.filesystem)

    def write_meta(self, info: DatasetInfo, robots: pa.Table) -> None:
        """Publish: robots.parquet, then info.json last, so the dataset exists only once
        everything it names is in place."""
        write_atomic(self.path(ROBOTS_PATH), parquet_bytes(robots), self.filesystem)
        write_atomic(self.path(INFO_PATH), info.model_dump_json(indent=2).encode(), self.filesystem)

    def verify_shard(self, shard: ShardInfo, *, content: bool = True) -> None:
        """Raise ShardIntegrityError unless the shard file exists with the recorded size and
        sha256; the committer, the reader and the coordinator all call this, so they agree
        on what 'intact' is. Without `content` the size only: for a commit whose writers
        hashed the very bytes they wrote."""
        path = self.shard_file(shard.name)
        found = self.filesystem.get_file_info(path)
        if found.type != pafs.FileType.File:
            raise ShardIntegrityError(f"shard {shard.name} is missing: no file at {path}")
        if found.size != shard.bytes:
            raise ShardIntegrityError(
                f"shard {shard.name} has {found.size} bytes, {shard.bytes} were recorded ({path})"
            )
        if not content:
            return
        actual = file_sha256(self.filesystem, path)
        if actual != shard.sha256:
            raise ShardIntegrityError(
                f"shard {shard.name} fails sha256 verification: recorded {shard.sha256}, file has "
                f"{actual} ({path} is corrupted or was replaced)"
            )
