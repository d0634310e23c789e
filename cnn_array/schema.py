"""Small YAML schema checker: every error is one line naming the file, the field path and what was
expected. Used for scenes and chip configurations."""
from __future__ import annotations

import math
import unicodedata
from pathlib import Path
from typing import Any

from templates.yamlio import load_yaml

__all__ = ["Doc"]


class Doc:
    """A loaded YAML mapping plus where it came from, with typed getters that name the field."""

    def __init__(self, data: Any, where: str, path: str = ""):
        self.data = data
        self.where = where
        self.path = path

    @classmethod
    def load(cls, source: str | Path, where: str | None = None) -> Doc:
        """Load a YAML file (or YAML text when ``source`` contains a newline) through the guarded
        reader ``templates.yamlio.load_yaml`` (size, alias, depth and duplicate-key limits)."""
        if isinstance(source, Path) or "\n" not in str(source):
            p = Path(source)
            data, where = load_yaml(p), where or str(p)
        else:
            where = where or "<text>"
            data = load_yaml(str(source), where)
        if not isinstance(data, dict):
            raise ValueError(f"{where}: expected a mapping of fields at the top level, got {type(data).__name__}")
        return cls(data, where)

    def fail(self, key: str, expected: str, got: Any = None) -> None:
        """Raise the one-line error for field ``key``."""
        shown = "" if got is None else f", got {got!r}"
        raise ValueError(f"{self.where}: {self._p(key)}: expected {expected}{shown}")

    def _p(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def check_keys(self, allowed: set[str]) -> None:
        """Refuse unknown fields (typos must not be ignored silently)."""
        for k in self.data:
            if k not in allowed:
                raise ValueError(f"{self.where}: {self._p(str(k))}: unknown field; "
                                 f"valid fields here: {', '.join(sorted(allowed))}")

    def has(self, key: str) -> bool:
        """Whether ``key`` is present."""
        return key in self.data

    def raw(self, key: str, default: Any = ...) -> Any:
        """The value of ``key`` as loaded (required unless a default is given)."""
        if key not in self.data:
            if default is ...:
                self.fail(key, "this field (it is required)")
            return default
        return self.data[key]

    def sub(self, key: str, default: Any = ...) -> Doc:
        """The mapping under ``key`` as a Doc."""
        v = self.raw(key, {} if default is ... else default)
        if not isinstance(v, dict):
            self.fail(key, "a mapping", v)
        return Doc(v, self.where, self._p(key))

    def number(self, key: str, default: Any = ..., lo: float | None = None, hi: float | None = None,
               positive: bool = False, integer: bool = False) -> float:
        """A finite number (optionally an integer, positive, or within [lo, hi])."""
        v = self.raw(key, default)
        if isinstance(v, str):
            try:
                v = float(v)
            except ValueError:
                pass
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            self.fail(key, "an integer" if integer else "a finite number", v)
        if integer and int(v) != v:
            self.fail(key, "an integer", v)
        if positive and v <= 0:
            self.fail(key, "a positive number", v)
        if lo is not None and v < lo or hi is not None and v > hi:
            self.fail(key, f"a number in [{lo}, {hi}]", v)
        return int(v) if integer else float(v)

    def text(self, key: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> str:
        """A string (optionally one of ``choices``) without control characters other than tab and
        newline (names and descriptions go into reports, file names and figure titles)."""
        v = self.raw(key, default)
        if not isinstance(v, str):
            self.fail(key, "a string", v)
        bad = next((c for c in v if unicodedata.category(c) == "Cc" and c not in "\t\n"), None)
        if bad is not None:
            self.fail(key, f"text without control characters (found U+{ord(bad):04X}; remove it)", v)
        if choices is not None and v not in choices:
            self.fail(key, f"one of {', '.join(choices)}", v)
        return v
