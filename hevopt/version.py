"""The version of hevopt, in a module of its own so that any module can name it without
importing the package's lazy re-exports."""

__version__ = "0.1.0"
