"""The version of the code (pyproject.toml carries the same; a test checks they agree)."""

__version__ = "0.3.0"
