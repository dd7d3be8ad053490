"""The ``kinepose`` command line (``kinepose demo|fit|formats|plot``)."""

from .main import main

__all__ = ["main"]
