"""Typed per-tick traces: a dataclass whose fields are numpy columns, preallocated and filled one tick at a time.

A subclass declares its columns as `np.ndarray` fields and their per-sample shapes in `SHAPES` (a name → shape
of one sample, or a callable of the experiment's sizes); `allocate` makes the buffers, `append` writes one tick
(doubling the buffers when a run outlasts its estimate), and `view()` is the same dataclass over the ticks
written so far, which metrics and plots read. `row()` is the newest tick as one log message (`json_schema` is its
schema, from the columns' DESCRIPTIONS), and `from_log` reads those messages back into the same trace, value for
value (JSON keeps every float64; NaN is written as null and read back as NaN), so that metrics computed from a
trace can be computed again from a log.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, TypeVar

from pathlib import Path

import numpy as np

T = TypeVar("T", bound="Trace")


@dataclasses.dataclass(kw_only=True)
class Trace:
    DTYPES: ClassVar[dict[str, Any]] = {}  # columns that are not float64
    DESCRIPTIONS: ClassVar[dict[str, str]] = {}  # column → what it holds, with its unit (frame, order)
    n: int = 0

    @classmethod
    def allocate(cls: type[T], capacity: int, shapes: dict[str, tuple[int, ...]]) -> T:
        """Empty buffers for `capacity` ticks; `shapes` gives every column's per-sample shape."""
        columns = set(cls._columns())
        if set(shapes) != columns:
            raise ValueError(f"{cls.__name__}: shapes for {sorted(shapes)}, columns {sorted(columns)}")
        capacity = max(int(capacity), 1)
        return cls(n=0, **{k: np.zeros((capacity, *shape), dtype=cls.DTYPES.get(k, float))
                           for k, shape in shapes.items()})

    @classmethod
    def _columns(cls) -> tuple[str, ...]:
        """The column names, looked up once per class (append runs every tick)."""
        names = cls.__dict__.get("_column_names")
        if names is None:
            names = tuple(f.name for f in dataclasses.fields(cls) if f.name != "n")
            setattr(cls, "_column_names", names)
        return names

    def append(self, **values: Any) -> None:
        """One tick: a value for every column."""
        names = self._columns()
        if self.n == len(getattr(self, names[0])):
            for k in names:
                buf = getattr(self, k)
                setattr(self, k, np.concatenate([buf, np.zeros_like(buf)]))
        for k in names:
            getattr(self, k)[self.n] = values[k]
        self.n += 1

    def view(self: T) -> T:
        """The ticks written so far (views, not copies)."""
        return dataclasses.replace(self, **{k: getattr(self, k)[:self.n] for k in self._columns()})

    def row(self) -> dict[str, Any]:
        """The newest tick, one value per column (what a log's trace topic holds per message)."""
        return {k: getattr(self, k)[self.n - 1] for k in self._columns()}

    def json_schema(self, title: str) -> dict[str, Any]:
        """The JSON schema of `row()` messages: each column's type and its DESCRIPTIONS entry."""
        from quadcal.record.schemas import schema

        def kind(column: np.ndarray) -> str:
            if column.ndim > 1:
                return "array"
            return {"b": "boolean", "i": "integer"}.get(column.dtype.kind, "number")

        return schema(title, {k: (kind(getattr(self, k)), self.DESCRIPTIONS[k]) for k in self._columns()})

    @classmethod
    def from_log(cls: type[T], path: Path, topic: str, shapes: dict[str, tuple[int, ...]]) -> T:
        """The trace a log's `topic` holds, one message per tick (see `row`); a LogError if a column is missing."""
        from quadcal.record.reader import topic_arrays

        arrays = topic_arrays(path, topic, list(cls._columns()))
        n = len(arrays["t_ns"])
        trace = cls.allocate(n, shapes)
        for k in cls._columns():
            getattr(trace, k)[:n] = arrays[k].reshape((n, *shapes[k]))
        trace.n = n
        return trace.view()
