"""Built-in parts.

>>> default_part().name, len(default_part().vertices)
('house', 5)
"""

from __future__ import annotations

import json
from importlib import resources

from .part import Part
from .part_io import part_from_dict


def default_part() -> Part:
    """The built-in default part, "house": a 4 cm square with a 2 cm roof (a pentagon)."""
    text = resources.files("palmopt").joinpath("data/house.json").read_text(encoding="utf-8")
    return part_from_dict(json.loads(text), source="house")
