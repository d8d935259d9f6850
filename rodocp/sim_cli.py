"""``rodocp simulate`` (registered by :mod:`rodocp.cli`)."""

from __future__ import annotations


def add_parser(sub) -> None:
    """Register the ``simulate`` sub-command (dynamics)."""
    return None
