"""Error text stored for users (job and shard errors): what went wrong, without the
server's file system. Anyone may read a job, so a path names its place under the home
folder ("datasets/x/data/shard-00000.parquet") or, outside it, only its last part."""

from __future__ import annotations

import re
from pathlib import Path

_ABSOLUTE_PATH = re.compile(r"(?<![\w.:/~-])/(?:[^\s'\"/:,()\[\]]+/)*([^\s'\"/:,()\[\]]+)")


def scrub_paths(text: str, home: Path) -> str:
    for prefix in {str(home.resolve()), str(home)}:
        text = text.replace(prefix + "/", "")
    return _ABSOLUTE_PATH.sub(r"\1", text)


def public_error(error: BaseException, home: Path) -> str:
    """'<type>: <last line of the message>': a Ray task's error carries the remote traceback
    before its last line, the line that says what happened."""
    lines = str(error).strip().splitlines()
    return f"{type(error).__name__}: {scrub_paths(lines[-1] if lines else '', home)}"
