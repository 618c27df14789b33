"""The installed version, in one place: ``pyproject.toml``, read from the package's metadata."""

from importlib import metadata

try:
    __version__ = metadata.version("lqrdob-casadi")
except metadata.PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = ["__version__"]
