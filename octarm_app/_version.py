"""The installed package's version (from its metadata)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("octarm_app")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
