"""Metadata values in a log: a string as itself, anything else as compact JSON text.

MCAP metadata maps strings to strings; `"command": "run-mpc"` reads as it is written. Numbers, booleans,
null, lists and mappings are JSON (`"seed": "0"`, `"provenance": "{...}"`). Reading inverts this for every
value that parses as JSON and keeps the others as strings (logs written before this rule hold strings as
JSON text, `"\"run-mpc\""`, which decode to the same string).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any


def metadata_section(values: Mapping[str, Any]) -> dict[str, str]:
    """A metadata section of plain builtin values (str, numbers, bool, None, lists, dicts)."""
    return {str(key): value if isinstance(value, str) else json.dumps(value, separators=(",", ":"))
            for key, value in values.items()}


def metadata_value(text: str) -> Any:
    """A metadata value decoded: JSON when it parses (a number past Python's digit limit or nesting too deep
    does not), else the string itself."""
    try:
        return json.loads(text)
    except (ValueError, RecursionError):
        return text
