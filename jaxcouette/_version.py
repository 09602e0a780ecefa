"""The package version (one place: pyproject reads it, jaxcouette.metadata records it)."""
__version__ = "0.2.0"
