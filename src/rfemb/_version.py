"""The installed rfemb version (``"0.0.0"`` when running from a source tree)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("rfemb")
except PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0"
