"""File names made from scenario and controller names."""

from __future__ import annotations

import re


def file_name(text: str) -> str:
    """``text`` with every run of characters unsafe in a file name made one "_"."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text)
