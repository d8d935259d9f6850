"""The ``rodocp`` command line: ``statics``, ``simulate``, ``collect``, ``fit``, ``control``,
``demo``; one module per command and :mod:`rodocp.cli.common` for what they share."""

from rodocp.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
