"""The package version: its own module so that the layers below the package root can name it without
importing the root (and the lazy API behind it)."""

__version__ = "0.1.0"
