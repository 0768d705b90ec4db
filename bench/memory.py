"""Resident memory of processes, read from /proc (Linux), for the scale benchmark."""

from __future__ import annotations

from pathlib import Path

PAGE_BYTES = 4096


def rss_bytes(pid: int) -> int:
    """Resident bytes of one process; 0 once it has gone."""
    try:
        return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * PAGE_BYTES
    except (FileNotFoundError, ProcessLookupError):
        return 0


def tree_rss_bytes(pid: int) -> int:
    """Resident bytes of a process and all its descendants (a driver and its Ray workers)."""
    children = Path(f"/proc/{pid}/task/{pid}/children")
    try:
        kids = [int(k) for k in children.read_text().split()]
    except FileNotFoundError:
        kids = []
    return rss_bytes(pid) + sum(tree_rss_bytes(k) for k in kids)
