"""Reading and writing parts as JSON (format ``palmopt-part/1``, see docs/formats.md).

>>> part = part_from_dict({"format": "palmopt-part/1", "name": "tri",
...                        "vertices": [[0, 0], [0.03, 0], [0, 0.03]]})
>>> [round(x, 12) for x in part_to_dict(part)["center_of_mass"]]
[0.01, 0.01]
>>> part_from_dict({"format": "palmopt-part/9", "vertices": []})
Traceback (most recent call last):
    ...
palmopt.errors.PartError: unknown part format 'palmopt-part/9' (this palmopt reads 'palmopt-part/1')
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from .errors import PartError
from .part import Part

PART_FORMAT = "palmopt-part/1"
MAX_FILE_BYTES = 10_000_000
_KNOWN_KEYS = {"format", "name", "vertices", "center_of_mass", "mass", "mu_max", "inertia"}


def part_from_dict(data: Any, source: str = "part") -> Part:
    """Build a part from the JSON object of a part file, validating its shape and values.

    Parameters
    ----------
    data
        The decoded JSON value.
    source
        Named in error messages (a file name, say).
    """
    if not isinstance(data, dict):
        raise PartError(f"{source}: a part file must hold a JSON object, got {type(data).__name__}")
    if "format" not in data:
        raise PartError(f"{source}: missing 'format' field (expected {PART_FORMAT!r})")
    if data["format"] != PART_FORMAT:
        raise PartError(f"unknown part format {data['format']!r} (this palmopt reads {PART_FORMAT!r})")
    unknown = sorted(set(data) - _KNOWN_KEYS)
    if unknown:
        raise PartError(f"{source}: unknown field(s) {', '.join(map(repr, unknown))}; known: {', '.join(sorted(_KNOWN_KEYS))}")
    if "vertices" not in data:
        raise PartError(f"{source}: missing 'vertices' field (a list of [x, y] pairs in metres)")
    kwargs: dict[str, Any] = {"vertices": data["vertices"]}
    for key in ("center_of_mass", "mass", "mu_max", "inertia", "name"):
        if key in data and data[key] is not None:
            kwargs[key] = data[key]
    if "name" not in kwargs and source != "part":
        kwargs["name"] = Path(source).stem
    return Part.from_vertices(**kwargs)


def part_to_dict(part: Part) -> dict[str, Any]:
    """The JSON object of a part file; reading it back gives the same part."""
    return {
        "format": PART_FORMAT,
        "name": part.name,
        "vertices": part.vertices.tolist(),
        "center_of_mass": part.center_of_mass.tolist(),
        "mass": part.mass,
        "mu_max": part.mu_max,
        "inertia": part.inertia,
    }


def load_part(path: str | os.PathLike[str]) -> Part:
    """Read a part file; every problem is a one-line :class:`PartError`.

    Examples
    --------
    >>> load_part("/nonexistent/part.json")
    Traceback (most recent call last):
        ...
    palmopt.errors.PartError: cannot read part file '/nonexistent/part.json': No such file or directory
    """
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise PartError(f"part file '{p}' is {size} bytes; the limit is {MAX_FILE_BYTES} bytes")
        text = p.read_text(encoding="utf-8")
    except PartError:
        raise
    except UnicodeDecodeError as exc:
        raise PartError(f"part file '{p}' is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise PartError(f"cannot read part file '{p}': {exc.strerror or exc}") from None
    if not text.strip():
        raise PartError(f"part file '{p}' is empty")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PartError(f"part file '{p}' is not valid JSON (truncated?): {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    return part_from_dict(data, source=str(p))


def save_part(part: Part, path: str | os.PathLike[str]) -> None:
    """Write a part file (``palmopt-part/1``)."""
    Path(path).write_text(json.dumps(part_to_dict(part), indent=2) + "\n", encoding="utf-8")
