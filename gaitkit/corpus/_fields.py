"""Typed reading of one JSON object of a file: every error names the file and the key."""
from __future__ import annotations

import json
import math
import os

from gaitkit.errors import HTKFormatError, UsageError

_REQUIRED = object()


def load_json(path, what: str):
    """The parsed JSON of `path`; errors name the file (and line, column)."""
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except FileNotFoundError:
        raise UsageError(f"{path}: no such {what}") from None
    except OSError as exc:
        raise UsageError(f"cannot read the {what} {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise HTKFormatError(f"not UTF-8 text ({exc.reason})", path, offset=exc.start) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise HTKFormatError(f"not JSON: {exc.msg}", path, line=exc.lineno,
                             column=exc.colno) from None
    except RecursionError:
        raise HTKFormatError("not JSON: nested too deeply", path) from None


def _describe(value) -> str:
    names = {bool: "true/false", int: "a number", float: "a number", str: "a string",
             list: "a list", dict: "an object", type(None): "null"}
    text = json.dumps(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{names.get(type(value), type(value).__name__)} {text}"


def is_whole(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class Fields:
    """One JSON object of the file `path`, at the dotted key `prefix`.

    Every accessor checks the type and raises :class:`HTKFormatError`
    naming the file and the key (``key 'mask.input_static': ...``).
    """

    def __init__(self, data, path, prefix: str = ""):
        self.path = path
        self.prefix = prefix
        if not isinstance(data, dict):
            where = f"key '{prefix}': " if prefix else ""
            raise HTKFormatError(f"{where}expected a JSON object, found {_describe(data)}",
                                 path)
        self.data = data

    def key(self, key) -> str:
        return f"{self.prefix}.{key}" if self.prefix else str(key)

    def error(self, key, message) -> HTKFormatError:
        """The error for `key`: ``key 'a.b' is missing``, ``key 'a.b': expected ...``."""
        sep = " " if message.startswith(("is ", "does ")) else ": "
        return HTKFormatError(f"key '{self.key(key)}'{sep}{message}", self.path)

    def raw(self, key, default=_REQUIRED):
        if key not in self.data:
            if default is _REQUIRED:
                raise self.error(key, "is missing")
            return default
        return self.data[key]

    def _typed(self, key, ok, expected, default):
        v = self.raw(key, default)
        if v is default and default is not _REQUIRED:
            return v
        if not ok(v):
            raise self.error(key, f"expected {expected}, found {_describe(v)}")
        return v

    def string(self, key, default=_REQUIRED) -> str:
        return self._typed(key, lambda v: isinstance(v, str), "a string", default)

    def whole(self, key, default=_REQUIRED, *, minimum=None) -> int:
        v = self._typed(key, is_whole, "a whole number", default)
        if minimum is not None and is_whole(v) and v < minimum:
            raise self.error(key, f"expected a whole number >= {minimum}, found {v}")
        return v

    def optional_whole(self, key, *, minimum=None):
        if self.raw(key, None) is None:
            return None
        return self.whole(key, minimum=minimum)

    def number(self, key, default=_REQUIRED) -> float:
        return self._typed(key, is_number, "a finite number", default)

    def optional_number(self, key):
        if self.raw(key, None) is None:
            return None
        return float(self.number(key))

    def optional_string(self, key):
        if self.raw(key, None) is None:
            return None
        return self.string(key)

    def list(self, key, default=_REQUIRED) -> list:
        return self._typed(key, lambda v: isinstance(v, list), "a list", default)

    def strings(self, key, default=_REQUIRED) -> list:
        return self._typed(key, lambda v: isinstance(v, list)
                           and all(isinstance(x, str) for x in v), "a list of strings", default)

    def wholes(self, key, default=_REQUIRED) -> list:
        return self._typed(key, lambda v: isinstance(v, list) and all(is_whole(x) for x in v),
                           "a list of whole numbers", default)

    def numbers(self, key, default=_REQUIRED) -> list:
        return self._typed(key, lambda v: isinstance(v, list) and all(is_number(x) for x in v),
                           "a list of finite numbers", default)

    def object(self, key, default=_REQUIRED) -> "Fields":
        v = self.raw(key, default)
        if v is default and default is not _REQUIRED:
            return v
        if not isinstance(v, dict):
            raise self.error(key, f"expected an object, found {_describe(v)}")
        return Fields(v, self.path, self.key(key))

    def objects(self, key, default=_REQUIRED) -> list:
        """A list of objects, each as :class:`Fields` (key ``files[3]``)."""
        items = self.list(key, default)
        if items is default and default is not _REQUIRED:
            return items
        out = []
        for k, v in enumerate(items):
            if not isinstance(v, dict):
                raise HTKFormatError(f"key '{self.key(key)}[{k}]': expected an object, "
                                     f"found {_describe(v)}", self.path)
            out.append(Fields(v, self.path, f"{self.key(key)}[{k}]"))
        return out
