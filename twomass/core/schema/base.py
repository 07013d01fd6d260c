"""What every input schema shares: strict models, quantities with units, one error message.

Each file twomass reads (the plant file, the rig file, a feedback law, a profile's intent,
``loop_args.json``, run metadata) is a pydantic model declared once in this package. The
command line, the Python API and the notebooks load it through :func:`validate`, so a bad
value gives the same message everywhere: the file, the key, what is expected, and the value::

    params file plant.toml: J1 = -1.0: must be positive (N·m·s²)

The models are strict: unknown keys are refused, numbers are not read from strings or
booleans (``"true"`` is not 1.0, ``true`` is not 1), and every float must be finite.
"""

from __future__ import annotations

import json
import re
import tomllib
import typing
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from twomass.core.errors import TwomassError

__all__ = [
    "SchemaError",
    "Strict",
    "quantity",
    "count",
    "text",
    "validate",
    "read_toml",
    "read_json",
    "unit_of",
]


class SchemaError(TwomassError, ValueError):
    """An input file or value does not meet its schema; the message names the file and the key."""


class Strict(BaseModel):
    """Base of every input schema: unknown keys refused, no coercion across types, frozen."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False)


def quantity(unit: str, *, gt: float | None = None, ge: float | None = None, le: float | None = None,
             lt: float | None = None, description: str = ""):
    """A finite float field with its unit (shown in every message) and its range.

    Integers are accepted (``1`` is ``1.0``); booleans and strings are not.
    """
    return Annotated[float, Field(gt=gt, ge=ge, le=le, lt=lt, allow_inf_nan=False, description=description,
                                  json_schema_extra={"unit": unit})]


def count(*, ge: int | None = None, le: int | None = None, description: str = ""):
    """A whole-number field (``2.0`` and ``true`` are refused)."""
    return Annotated[int, Field(ge=ge, le=le, description=description, json_schema_extra={"unit": ""})]


def text(description: str = "", max_length: int = 10_000):
    """A string field."""
    return Annotated[str, Field(max_length=max_length, description=description)]


def _declared_unit(info) -> str:
    """The unit a field declares, also inside ``X | None`` (the FieldInfo of one union member)."""
    found = [info.json_schema_extra] + [getattr(m, "json_schema_extra", None) for m in info.metadata]
    for member in typing.get_args(info.annotation):
        found += [getattr(m, "json_schema_extra", None) for m in typing.get_args(member)[1:]]
    return next((d["unit"] for d in found if isinstance(d, dict) and d.get("unit")), "")


def unit_of(model: type[BaseModel], loc: tuple) -> str:
    """The unit declared for the field at ``loc`` (a pydantic error location), or ``""``."""
    current: Any = model
    unit = ""
    for part in loc:
        fields = getattr(current, "model_fields", None)
        if not fields or part not in fields:
            continue
        info = fields[part]
        unit = _declared_unit(info)
        current = _submodel(info.annotation)
    return unit


def _submodel(annotation):
    """The model a field holds (also as a member of ``X | Y``), or None."""
    for candidate in (annotation, *typing.get_args(annotation)):
        if isinstance(candidate, type) and issubclass(candidate, BaseModel):
            return candidate
    return None


def _plain_name(part) -> str:
    """A key as written when it is a plain word, else quoted (a newline or a space in a key shows)."""
    name = str(part)
    return name if name and name.isprintable() and not any(c.isspace() for c in name) else repr(name)


def _key(loc: tuple) -> str:
    """``("design", "umax")`` -> ``[design] umax``; list indices as ``K[2]``."""
    names = [_plain_name(p) for p in loc if not isinstance(p, int)]
    index = "".join(f"[{p}]" for p in loc if isinstance(p, int))
    if not names:
        return index or "the file"
    if len(names) == 1:
        return names[0] + index
    return f"[{'.'.join(names[:-1])}] {names[-1]}{index}"


def _expected(error: dict, unit: str) -> str:
    """What the field needed, as words (from pydantic's error type and context)."""
    kind, ctx = error["type"], error.get("ctx", {})
    in_unit = f" ({unit})" if unit else ""
    unit_after = f" {unit}" if unit else ""

    def num(key):
        v = ctx.get(key)
        return f"{v:g}" if isinstance(v, int | float) else str(v)

    bounds = {
        "greater_than": "positive" + in_unit if ctx.get("gt") == 0 else f"above {num('gt')}{unit_after}",
        "greater_than_equal": "non-negative" + in_unit if ctx.get("ge") == 0 else f"at least {num('ge')}{unit_after}",
        "less_than_equal": f"at most {num('le')}{unit_after}",
        "less_than": f"below {num('lt')}{unit_after}",
    }
    if kind in bounds:
        return f"must be {bounds[kind]}"
    words = {
        "float_type": f"must be a number{in_unit}, not {type(error.get('input')).__name__}",
        "int_type": "must be a whole number",
        "int_from_float": "must be a whole number",
        "bool_type": "must be true or false",
        "string_type": "must be text (a quoted string)",
        "finite_number": f"must be a finite number{in_unit}",
        "missing": f"is missing (a number in {unit})" if unit else "is missing",
        "list_type": "must be a list",
        "dict_type": "must be a table",
        "model_type": "must be a table",
        "model_attributes_type": "must be a table",
        "literal_error": f"must be one of {ctx.get('expected', '')}",
        "too_short": f"must have at least {ctx.get('min_length')} items",
        "too_long": f"must have at most {ctx.get('max_length')} items",
        "string_pattern_mismatch": "must be an upper-case mnemonic (letters and digits, a letter first)"
        if "A-Z" in str(ctx.get("pattern", "")) else f"must match {ctx.get('pattern')}",
        "string_too_long": f"must be at most {ctx.get('max_length')} characters",
    }
    if kind in words:
        return words[kind]
    return str(error.get("msg", kind)).removeprefix("Value error, ")


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _keys_at(model: type[BaseModel], loc: tuple) -> list[str]:
    """The keys the (sub)model at ``loc``'s parent takes, for an unknown key's message."""
    current: Any = model
    for part in loc[:-1]:
        fields = getattr(current, "model_fields", {})
        if part not in fields:
            return []
        current = _submodel(fields[part].annotation)
    return list(getattr(current, "model_fields", {}))


#: How pydantic names a member of a union in an error's location (not a key of the file).
_UNION_TAG = re.compile(r"^(function-(after|before|wrap|plain)|dict|list|tuple|set|nullable|constrained-\w+)\[.*\]$"
                        r"|^(str|float|int|bool|none|dict|list)$")


def _union_tag(part) -> bool:
    """A location part pydantic adds for a member of a union (``function-after[...]``, ``str``)."""
    return isinstance(part, str) and _UNION_TAG.match(part) is not None


def _without_tags(error: dict) -> tuple:
    """An error's location without the union tags (never the first part, a file's own key, nor an
    unknown key itself, whatever its name)."""
    loc = error["loc"]
    last = len(loc) - 1 if error["type"] == "extra_forbidden" else len(loc)
    return tuple(p for i, p in enumerate(loc) if i == 0 or i >= last or not _union_tag(p))


def message(model: type[BaseModel], exc: ValidationError, where: str) -> str:
    """The first error of ``exc`` as one line: ``WHERE: KEY = VALUE: EXPECTED`` (more: counted)."""
    errors = [{**e, "loc": _without_tags(e)} for e in exc.errors(include_url=False)]
    errors = [e for i, e in enumerate(errors) if i == 0 or e["loc"] != errors[0]["loc"][: len(e["loc"])]]
    first = errors[0]
    key = _key(first["loc"])
    expected = _expected(first, unit_of(model, first["loc"]))
    if first["type"] == "extra_forbidden":
        keys = _keys_at(model, first["loc"])
        line = f"{where}: unknown key {key}" + (f" (keys: {', '.join(keys)})" if keys else "")
    elif not first["loc"]:
        line = f"{where}: {expected}"
    elif first["type"] in ("missing", "model_type", "model_attributes_type"):
        line = f"{where}: {key} {expected}"
    else:
        line = f"{where}: {key} = {_shown(first.get('input'))}: {expected}"
    if len(errors) > 1:
        line += f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})"
    return line


def validate(model: type[BaseModel], data: Any, where: str):
    """``model`` validated from ``data``, or :class:`SchemaError` naming ``where`` and the key."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise SchemaError(message(model, exc, where)) from None
    except (OverflowError, RecursionError) as exc:  # a number too large for an int, a nesting too deep
        raise SchemaError(f"{where}: unreadable value ({exc})") from None


def _text(path: Path, what: str) -> str:
    """The file's text; :class:`SchemaError` naming ``what`` and the path when it cannot be read."""
    try:
        return path.read_text()
    except FileNotFoundError:
        raise SchemaError(f"{what} not found: {path}") from None
    except IsADirectoryError:
        raise SchemaError(f"{what} {path} is a directory, not a file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SchemaError(f"{what} {path} cannot be read: {exc}") from None


def read_toml(path: str | Path, what: str) -> dict:
    """A TOML file as a dict; :class:`SchemaError` naming ``what`` and the path when missing or invalid."""
    path = Path(path)
    try:
        return tomllib.loads(_text(path, what))
    except tomllib.TOMLDecodeError as exc:
        raise SchemaError(f"{what} {path} is not valid TOML: {exc}") from None


def read_json(path: str | Path, what: str) -> Any:
    """A JSON file's value; :class:`SchemaError` naming ``what`` and the path when missing or invalid.

    ``NaN`` and ``Infinity`` (which Python's json accepts) are refused: they are not JSON.
    """
    path = Path(path)

    def constant(name):
        raise ValueError(f"{name} is not a JSON number")

    text = _text(path, what)
    try:
        return json.loads(text, parse_constant=constant)
    except (ValueError, RecursionError) as exc:
        raise SchemaError(f"{what} {path} is not valid JSON: {exc}") from None
