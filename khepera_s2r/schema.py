"""Checking parsed JSON against the JSON Schema documents the project writes (the MCAP channel
schemas in ``logbook.SCHEMAS``, the evolution checkpoint): the subset they use, compiled once into
nested checks so reading an hour-long log stays fast.

Supported: ``type`` (object, array, integer, number, string, boolean, null), ``properties``,
``required``, ``items``, ``minItems``, ``maxItems``, ``enum``, ``anyOf``; ``title`` is ignored and
fields beyond ``properties`` are allowed. Stricter than JSON Schema in two ways, as the readers need:
an integer is a JSON integer (not 2.0), and a number is finite (Python's json reads NaN).
"""

from __future__ import annotations

import math
from typing import Any, Callable

Check = Callable[[Any], None]

_TYPES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "object": (lambda v: type(v) is dict, "an object"),
    "array": (lambda v: type(v) is list, "a list"),
    "integer": (lambda v: type(v) is int, "an integer"),
    "number": (lambda v: type(v) is int or (type(v) is float and math.isfinite(v)), "a number"),
    "string": (lambda v: type(v) is str, "a string"),
    "boolean": (lambda v: type(v) is bool, "true or false"),
    "null": (lambda v: v is None, "null"),
}
# the Python types json gives for a bare scalar schema, for the inlined fast paths
_PY = {"integer": frozenset({int}), "number": frozenset({int, float}), "string": frozenset({str}),
       "boolean": frozenset({bool}), "null": frozenset({type(None)})}


def _bare(schema: dict) -> str | None:
    """The type of a schema that is nothing but a scalar type, else None."""
    kind = schema.get("type")
    return kind if kind in _PY and set(schema) <= {"type", "title"} else None


def _finite(values) -> bool:
    try:
        return math.isfinite(sum(values))   # inf and NaN survive a sum
    except OverflowError:                    # an integer beyond any float
        return all(map(_TYPES["number"][0], values))


class Mismatch(ValueError):
    """A value that does not match; ``path`` is where (``proximity[3]``, ``command.left``)."""

    def __init__(self, problem: str):
        super().__init__(problem)
        self.problem, self._parts = problem, []

    def inside(self, part: str) -> "Mismatch":
        self._parts.append(part)
        return self

    @property
    def path(self) -> str:
        return "".join(reversed(self._parts)).lstrip(".")


def _shown(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def compile_schema(schema: dict) -> Check:
    """A function that returns None for a matching value and raises ``Mismatch`` otherwise."""
    checks: list[Check] = []
    kind = schema.get("type")
    is_record = "properties" in schema or "required" in schema
    if kind is not None and not (kind == "object" and is_record):   # a record checks its own
        ok, name = _TYPES[kind]

        def check_type(v):
            if not ok(v):
                raise Mismatch(f"expected {name}, got {_shown(v)}")
        checks.append(check_type)
    if "enum" in schema:
        allowed = list(schema["enum"])

        def check_enum(v):
            if v not in allowed:
                raise Mismatch(f"{_shown(v)} is not one of {', '.join(map(str, allowed))}")
        checks.append(check_enum)
    if "anyOf" in schema:
        options = [compile_schema(s) for s in schema["anyOf"]]
        nullable = any(_bare(s) == "null" for s in schema["anyOf"])

        def check_any(v):
            if v is None and nullable:
                return
            errors = []
            for option in options:
                try:
                    return option(v)
                except Mismatch as e:
                    errors.append(e)
            # the most telling failure: one that got past the type check (it has a path)
            raise max(errors, key=lambda e: len(e.path))
        checks.append(check_any)
    if is_record:
        scalars = [(k, _PY[_bare(sub)], _bare(sub) == "number", _TYPES[_bare(sub)])
                   for k, sub in schema.get("properties", {}).items() if _bare(sub)]
        nested = [(k, compile_schema(sub)) for k, sub in schema.get("properties", {}).items()
                  if not _bare(sub)]
        required = list(schema.get("required", []))

        def check_object(v):
            if type(v) is not dict:
                raise Mismatch(f"expected an object, got {_shown(v)}")
            for key in required:
                if key not in v:
                    raise Mismatch("missing").inside(f".{key}")
            for key, types, number, (ok, name) in scalars:
                if key in v:
                    x = v[key]
                    if type(x) not in types or (number and not ok(x)):
                        raise Mismatch(f"expected {name}, got {_shown(x)}").inside(f".{key}")
            for key, check in nested:
                if key in v:
                    try:
                        check(v[key])
                    except Mismatch as e:
                        raise e.inside(f".{key}") from None
        checks.append(check_object)
    lo, hi = schema.get("minItems"), schema.get("maxItems")
    if lo is not None or hi is not None:
        def check_length(v):
            if (lo is not None and len(v) < lo) or (hi is not None and len(v) > hi):
                want = f"{lo}" if lo == hi else f"{lo or 0}..{'' if hi is None else hi}"
                raise Mismatch(f"expected {want} items, got {len(v)}")
        checks.append(check_length)
    if "items" in schema:
        items = schema["items"]
        item = compile_schema(items)
        kind = _bare(items)

        def check_items(v):
            if kind and set(map(type, v)) <= _PY[kind] and (kind != "number" or _finite(v)):
                return   # the common case, at C speed
            for i, x in enumerate(v):
                try:
                    item(x)
                except Mismatch as e:
                    raise e.inside(f"[{i}]") from None
        checks.append(check_items)
    if len(checks) == 1:
        return checks[0]

    def check_all(v):
        for c in checks:
            c(v)
    return check_all
