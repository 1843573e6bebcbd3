"""Markdown table rows whose cells may hold any text."""

from __future__ import annotations

from collections.abc import Iterable


def table_row(cells: Iterable[str]) -> str:
    """One Markdown table row; a ``|`` inside a cell (a scenario's name, say) is escaped."""
    return "| " + " | ".join(str(cell).replace("|", "\\|") for cell in cells) + " |"
