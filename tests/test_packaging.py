"""The wheel carries every module of the tree. The package list in pyproject.toml is
explicit (the rooms sit at the top level and install as morphid.<room>), so a new
subpackage would otherwise be missing from a user's install without any sign."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ROOMS = ("schemas", "services", "trainer", "workers")
SHIPPED_SUFFIXES = {".py", ".mako", ".html", ".js", ".css"}  # code, templates, the web page


def tree_modules() -> set[str]:
    return {
        f"morphid/{path.relative_to(REPO).as_posix()}"
        for room in ROOMS
        for path in (REPO / room).rglob("*")
        if path.is_file() and path.suffix in SHIPPED_SUFFIXES and "__pycache__" not in path.parts
    }


def build_wheel(workdir: Path) -> Path:
    """Builds from a copy, so the checkout gets no build/ or egg-info folders."""
    source = workdir / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, source / name)
    for room in ROOMS:
        shutil.copytree(REPO / room, source / room, ignore=shutil.ignore_patterns("__pycache__"))
    dist = workdir / "dist"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(dist), str(source)],
        check=True,
        capture_output=True,
    )
    return next(dist.glob("morphid-*.whl"))


def test_wheel_holds_every_module_of_the_tree_and_nothing_outside_morphid(tmp_path: Path) -> None:
    with zipfile.ZipFile(build_wheel(tmp_path)) as wheel:
        shipped = {name for name in wheel.namelist() if not name.startswith("morphid-0")}
    assert shipped == tree_modules()
