"""YAML as people write it: PyYAML's YAML 1.1 reads `1e-5` as a string; here it is the number YAML 1.2 means.

`load(text, source, error)` parses with that one change and turns a syntax error into one line naming
`source` and the line and column.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

from quadcal.errors import InputError

# YAML 1.2 core-schema floats, which include exponents without a dot (1e-5, 2E3) that YAML 1.1 lacks.
_FLOAT_1_2 = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$|^[-+]?\.(?:inf|Inf|INF)$"
                        r"|^\.(?:nan|NaN|NAN)$")


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats."""


_Loader.yaml_implicit_resolvers = {key: [(tag, rx) for tag, rx in resolvers if tag != "tag:yaml.org,2002:float"]
                                   for key, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_1_2, list("-+0123456789."))


def load(text: str, source: str, error: type[InputError] = InputError) -> Any:
    """Parse YAML text; a syntax error raises `error` with one line: "<source>: not valid YAML at line L, column C"."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise error(f"{source}: not valid YAML{where}: {getattr(exc, 'problem', exc)}") from None
