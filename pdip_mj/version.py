"""The package version, read by ``pyproject.toml`` and shown by ``pdip-mj --version``."""

__all__ = ["__version__"]

__version__ = "0.4.0"
