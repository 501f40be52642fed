"""Reading JSON from outside (manifests, codes, style sets, sidecar strings, request bodies) within
limits: a size cap checked before reading and a nesting-depth cap checked before parsing, so a
deeply nested or huge document is one :class:`~linestyle.errors.LineStyleError` line, never a
``RecursionError`` or an exhausted memory.

>>> parse_json('{"a": [1, 2]}', "codes.json")
{'a': [1, 2]}
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from .errors import LineStyleError

__all__ = ["MAX_JSON_BYTES", "MAX_JSON_DEPTH", "json_depth", "parse_json", "read_json"]

MAX_JSON_BYTES = 64 * 1024 * 1024  # the largest JSON document read (a style set is a few MB)
MAX_JSON_DEPTH = 64  # nesting levels; linestyle's own files use fewer than 8

_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.S)


def json_depth(data: bytes | str) -> int:
    """The largest nesting depth of ``[``/``{`` in a JSON text (brackets inside strings ignored);
    vectorised, so it costs milliseconds on megabytes."""
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else bytes(data)
    if b"[" not in raw and b"{" not in raw:
        return 0
    bare = np.frombuffer(_STRING.sub(b'""', raw), dtype=np.uint8)
    step = np.zeros(bare.shape, np.int32)
    step[(bare == ord("[")) | (bare == ord("{"))] = 1
    step[(bare == ord("]")) | (bare == ord("}"))] = -1
    return int(np.cumsum(step).max(initial=0))


def parse_json(
    data: bytes | str,
    where: str,
    error: type[LineStyleError] = LineStyleError,
    *,
    max_bytes: int = MAX_JSON_BYTES,
    max_depth: int = MAX_JSON_DEPTH,
    advice: str = "fix or replace the file",
    allow_nan: bool = True,
) -> Any:
    """Parse a JSON document from ``where`` (a file name or "request body" for messages).

    Raises ``error`` in one line when it is larger than ``max_bytes``, nested deeper than
    ``max_depth``, not UTF-8 or not JSON (with the line and column of the fault); ``allow_nan=False``
    also refuses the ``NaN``/``Infinity`` literals Python writes (a code must be finite).
    """
    size = len(data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data)
    if size > max_bytes:
        raise error(f"{where}: {size} bytes of JSON is over the {max_bytes}-byte limit; {advice}")
    depth = json_depth(data)
    if depth > max_depth:
        raise error(f"{where}: JSON nested {depth} levels deep (limit {max_depth}); {advice}")
    try:
        text = data.decode("utf-8") if isinstance(data, bytes | bytearray) else data
        if allow_nan:
            return json.loads(text)
        return json.loads(text, parse_constant=_refuse_constant)
    except UnicodeDecodeError:
        raise error(f"{where}: not UTF-8 text; {advice}") from None
    except json.JSONDecodeError as exc:
        raise error(
            f"{where}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno}); {advice}"
        ) from None
    except (ValueError, RecursionError) as exc:
        raise error(f"{where}: not valid JSON ({exc}); {advice}") from None


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


def read_json(
    path: str | os.PathLike,
    error: type[LineStyleError] = LineStyleError,
    *,
    max_bytes: int = MAX_JSON_BYTES,
    max_depth: int = MAX_JSON_DEPTH,
    advice: str = "fix or replace the file",
    where: str | None = None,
    allow_nan: bool = True,
) -> Any:
    """Read and parse the JSON file ``path`` within the limits of :func:`parse_json` (the size is
    checked before reading)."""
    path = Path(path)
    where = where or str(path)
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise error(
                f"{where}: {size} bytes of JSON is over the {max_bytes}-byte limit; {advice}"
            )
        data = path.read_bytes()
    except OSError as exc:
        raise error(f"{where}: cannot be read ({exc.strerror or exc}); {advice}") from None
    return parse_json(
        data,
        where,
        error,
        max_bytes=max_bytes,
        max_depth=max_depth,
        advice=advice,
        allow_nan=allow_nan,
    )
