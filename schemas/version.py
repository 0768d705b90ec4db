"""The installed distribution's version. pyproject.toml is its one source; every room that
stamps a dataset, a model or an API document reads it from the package metadata."""

from importlib.metadata import version

__version__ = version("morphid")
