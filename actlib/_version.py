"""The library's version (one place; pyproject.toml states the same for packaging, checked by a test)."""

__version__ = "0.1.0"
