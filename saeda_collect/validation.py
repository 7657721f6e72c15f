r"""JSON Schema validation of every document this toolkit writes or reads.

Schemas live in `schemas/` (shipped as the package `saeda_collect.schemas`).
Each carries `x-schema-version` "MAJOR.MINOR"; a document written by a newer
major version is refused with the saeda version that reads it. Every pattern in
them ends in `$(?!\n)`: jsonschema searches with Python's `re`, whose `$` also
matches before a trailing newline (ECMA's does not; the look-ahead suits both).
"""

from __future__ import annotations

import json
import re
import reprlib
import unicodedata
from functools import cache
from importlib import resources
from typing import Any

import jsonschema

from saeda_collect.errors import SaedaError, SchemaError

# Characters that are not what a reader sees, by Unicode category: controls (Cc: C0, DEL and C1;
# a newline forges a line of label history, an escape code drives the terminal), format
# characters (Cf: U+202E reverses the text after it, U+200B and U+FEFF are invisible), line and
# paragraph separators (Zl, Zp: U+2028 breaks a line), surrogates (Cs) and private use (Co).
HIDDEN_CATEGORIES = frozenset({"Cc", "Cf", "Zl", "Zp", "Cs", "Co"})


@cache
def load_schema(name: str) -> dict[str, Any]:
    """The schema `schemas/<name>.schema.json` as a dict."""
    text = resources.files("saeda_collect").joinpath("schemas", f"{name}.schema.json").read_text()
    schema: dict[str, Any] = json.loads(text)  # our own schema files: each one JSON object
    return schema


def schema_version(name: str) -> str:
    version: str = load_schema(name)["x-schema-version"]
    return version


def check_schema_version(name: str, found: str, source: str) -> None:
    """Refuse a document whose major schema version is newer than this package reads."""
    ours = int(schema_version(name).split(".")[0])
    theirs = int(str(found).split(".")[0])
    if theirs > ours:
        raise SchemaError(
            f"{source}: {name} schema version {found} is newer than this saeda reads "
            f"({schema_version(name)}); upgrade saeda to a release that reads {name} schema {theirs}.x"
        )


def validate(document: Any, name: str, source: str) -> None:
    """Validate `document` against schema `name`; SchemaError names `source` and the field."""
    validator = jsonschema.Draft202012Validator(load_schema(name))
    error = jsonschema.exceptions.best_match(validator.iter_errors(document))
    if error is not None:
        raise SchemaError(f"{source}: {_problem(error)}")


def schema_problems(document: Any, name: str, source: str) -> list[str]:
    """Every way `document` breaks schema `name`, in field order: one line each, naming
    `source` and the field (for a file a person wrote, who should see them all at once)."""
    validator = jsonschema.Draft202012Validator(load_schema(name))
    return [f"{source}: {problem}" for problem in sorted(_problem(e) for e in validator.iter_errors(document))]


def _problem(error: jsonschema.ValidationError) -> str:
    """'field a/b: what is wrong'. A key that `propertyNames` refuses is named as the field,
    with what its schema's description says it is not (e.g. "an option of driver walabot")."""
    path = [str(p) for p in error.absolute_path]
    if "propertyNames" in error.absolute_schema_path and error.validator == "enum":
        allowed = ", ".join(sorted(error.validator_value))
        what = error.schema.get("description", "a key allowed here")
        return f"field {'/'.join([*path, str(error.instance)])}: not {what}; use one of {allowed}"
    return f"field {'/'.join(path) or '(top level)'}: {error.message}"


def check_text(value: str, field: str, source: str, *, error: type[SaedaError] = SchemaError) -> str:
    """Refuse a name, label or note holding a control or invisible character (HIDDEN_CATEGORIES);
    `error` names `source`, the field and the character."""
    for position, char in enumerate(value):
        category = unicodedata.category(char)
        if category in HIDDEN_CATEGORIES:
            raise error(
                f"{source}: {field} {reprlib.repr(value)} holds control character {char!r} (U+{ord(char):04X}, "
                f"Unicode category {category}) at position {position}; use plain text, with no newlines, "
                "escape codes or invisible characters"
            )
    return value


def check_session_id(session_id: str) -> str:
    """Refuse a session id that is not a plain name of the form the writer makes (no `.`, `..`, `/`, `\\`)."""
    if not re.search(load_schema("session")["properties"]["session_id"]["pattern"], session_id):
        raise SchemaError(
            f"session id {reprlib.repr(session_id)} is not a plain name: letters, digits, "
            "'_', '.' and '-', starting with a letter or digit, at most 128 characters"
        )
    return session_id
