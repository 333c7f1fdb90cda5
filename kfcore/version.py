"""The version of kfcore (one place: the package, the store provenance and ``kf --version`` read it)."""

__all__ = ["__version__"]

__version__ = "0.1.0"
