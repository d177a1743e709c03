"""The JSON Schema of a config and what is read from it: validation errors a person
understands (each at its JSON pointer, inside a oneOf the error of the branch the user meant)
and the defaults, written once in the schema and filled into a config."""

from __future__ import annotations

import copy
import difflib
import json
from collections.abc import Callable, Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

import jsonschema
from jsonschema.exceptions import ValidationError, best_match

from assessment.errors import ConfigIssue

SCHEMA_PATH = Path(__file__).with_name("schema") / "config.schema.json"


@lru_cache(maxsize=1)
def schema() -> dict:
    """The JSON Schema (draft 2020-12) of a config."""
    with SCHEMA_PATH.open(encoding="utf-8") as fh:
        return json.load(fh)


@lru_cache(maxsize=1)
def _validator() -> jsonschema.Draft202012Validator:
    return jsonschema.Draft202012Validator(schema())


def validation_issues(data: Mapping[str, Any]) -> list[ConfigIssue]:
    """Every schema violation of ``data`` as ConfigIssues, sorted by pointer."""
    issues = {}
    for error in _validator().iter_errors(data):
        for leaf in _meant_errors(error):
            issue = issue_from(leaf)
            issues.setdefault((issue.pointer, issue.message), issue)
    return sorted(issues.values(), key=lambda i: (i.pointer, i.message))


def json_pointer(path) -> str:
    return "".join("/" + str(p).replace("~", "~0").replace("/", "~1") for p in path)


def _meant_errors(error: ValidationError) -> list[ValidationError]:
    """The errors of the branch of a oneOf/anyOf that the user meant, every one of them (so a
    typo inside ``system`` reads as that key's error, not as "must be a text"): the branches
    whose type or discriminating constant the value does not have are not meant; of the
    others, the one with the fewest errors. Any other error stands for itself."""
    if error.validator not in ("oneOf", "anyOf") or not error.context:
        return [error]
    branches: dict[int, list[ValidationError]] = {}
    for sub in error.context:
        branches.setdefault(sub.relative_schema_path[0], []).append(sub)
    meant = {i: errs for i, errs in branches.items() if not any(map(_not_meant, errs))}
    if not meant:
        return [error]
    errors = min(meant.values(), key=len)
    return [leaf for sub in errors for leaf in _meant_errors(sub)]


def _not_meant(error: ValidationError) -> bool:
    """An error that says the value is of another kind than the branch: a wrong type of the
    value itself, or a wrong constant of one of its keys (the branch's discriminator)."""
    depth = len(error.relative_path)
    return (error.validator == "type" and depth == 0) or (error.validator == "const" and depth == 1)


def issue_from(error: ValidationError) -> ConfigIssue:
    """The issue of one schema error, in words: at its pointer (a missing or unknown key at
    the key's own pointer), with close matches of a misspelt key or choice."""
    choice = _choice_of_keys(error)
    if choice is not None:
        return choice
    # oneOf/anyOf say "not valid under any of the given schemas"; the closest branch says why.
    while error.validator in ("oneOf", "anyOf") and error.context:
        error = best_match(error.context)
    pointer = json_pointer(error.absolute_path)
    words = _WORDS.get(error.validator)
    if words is None:
        return ConfigIssue(pointer, error.message)
    return words(error, pointer)


def _choice_of_keys(error: ValidationError) -> ConfigIssue | None:
    """An anyOf of required keys (a csv series: 'series' or 'file') names every choice."""
    if error.validator != "anyOf" or not all(
        set(branch) == {"required"} and len(branch["required"]) == 1
        for branch in error.validator_value
    ):
        return None
    keys = [branch["required"][0] for branch in error.validator_value]
    return ConfigIssue(
        f"{json_pointer(error.absolute_path)}/{keys[0]}",
        "give " + " or ".join(f"'{k}'" for k in keys),
    )


def _required(error: ValidationError, pointer: str) -> ConfigIssue:
    missing = error.message.split("'")[1] if "'" in error.message else error.message
    return ConfigIssue(f"{pointer}/{missing}", f"'{missing}' is required here")


def _unknown_key(error: ValidationError, pointer: str) -> ConfigIssue:
    allowed = list(error.schema.get("properties", {}))
    extras = sorted(set(error.instance) - set(allowed)) if isinstance(error.instance, dict) else []
    key = extras[0] if extras else "?"
    hint = did_you_mean(key, allowed) or (f" (allowed: {', '.join(allowed)})" if allowed else "")
    return ConfigIssue(f"{pointer}/{key}", f"unknown key '{key}'{hint}")


def _enum(error: ValidationError, pointer: str) -> ConfigIssue:
    value = error.validator_value
    choices = ", ".join(json.dumps(c) for c in value)
    hint = did_you_mean(str(error.instance), [str(c) for c in value])
    return ConfigIssue(pointer, f"{json.dumps(error.instance)} is not one of {choices}{hint}")


_KINDS = {
    "number": "a number",
    "integer": "a whole number",
    "string": "a text",
    "object": "an object",
    "array": "a list",
    "boolean": "true or false",
    "null": "null",
}


def _type(error: ValidationError, pointer: str) -> ConfigIssue:
    value = error.validator_value
    kinds = value if isinstance(value, list) else [value]
    wanted = " or ".join(_KINDS.get(k, k) for k in kinds)
    return ConfigIssue(pointer, f"must be {wanted}, not {json.dumps(error.instance)}")


_BOUNDS = {
    "minimum": "at least",
    "exclusiveMinimum": "greater than",
    "maximum": "at most",
    "exclusiveMaximum": "less than",
}


def _bound(error: ValidationError, pointer: str) -> ConfigIssue:
    return ConfigIssue(
        pointer,
        f"must be {_BOUNDS[error.validator]} {error.validator_value}, "
        f"not {json.dumps(error.instance)}",
    )


def _items(error: ValidationError, pointer: str) -> ConfigIssue:
    most = "at least" if error.validator == "minItems" else "at most"
    return ConfigIssue(pointer, f"must have {most} {error.validator_value} items")


#: Schema keyword -> the issue of an error of it.
_WORDS: dict[str, Callable[[ValidationError, str], ConfigIssue]] = {
    "required": _required,
    "additionalProperties": _unknown_key,
    "enum": _enum,
    "const": lambda e, p: ConfigIssue(p, f"must be {json.dumps(e.validator_value)}"),
    "type": _type,
    **dict.fromkeys(_BOUNDS, _bound),
    "minLength": lambda e, p: ConfigIssue(p, "must not be empty"),
    "minItems": _items,
    "maxItems": _items,
    "uniqueItems": lambda e, p: ConfigIssue(p, "must not repeat an item"),
}


def did_you_mean(word: str, choices) -> str:
    close = difflib.get_close_matches(word, list(choices), n=3, cutoff=0.6)
    return f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""


def fill_defaults(data: Mapping[str, Any]) -> dict:
    """A copy of ``data`` (valid against the schema) with every schema default filled in.

    Follows $ref, properties, allOf and the if/then branches that apply, and the oneOf branch
    that the value satisfies, so defaults are written once: in the schema.
    """
    out = copy.deepcopy(dict(data))
    root = schema()
    fill(root, out, root)
    return out


def _resolve(node: Mapping[str, Any], root: Mapping[str, Any]) -> Mapping[str, Any]:
    while "$ref" in node:
        ref = node["$ref"]
        assert ref.startswith("#/"), ref
        target: Any = root
        for part in ref[2:].split("/"):
            target = target[part]
        extra = {k: v for k, v in node.items() if k != "$ref"}
        node = {**target, **extra} if extra else target
    return node


def fill(node: Mapping[str, Any], value: Any, root: Mapping[str, Any]) -> None:
    """Write the defaults of schema ``node`` (within ``root``) into ``value``, in place."""
    node = _resolve(node, root)
    for sub in node.get("allOf", []):
        sub = _resolve(sub, root)
        if "if" not in sub:
            fill(sub, value, root)
        elif "then" in sub and _is_valid(sub["if"], value, root):
            fill(sub["then"], value, root)
    for key in ("oneOf", "anyOf"):
        met = next((sub for sub in node.get(key, []) if _is_valid(sub, value, root)), None)
        if met is not None:
            fill(met, value, root)
    if isinstance(value, dict):
        _fill_properties(node, value, root)
    if isinstance(value, list) and isinstance(node.get("items"), Mapping):
        for item in value:
            fill(node["items"], item, root)


def _fill_properties(node: Mapping[str, Any], value: dict, root: Mapping[str, Any]) -> None:
    for name, prop in node.get("properties", {}).items():
        if prop is True:
            continue
        prop_r = _resolve(prop, root)
        if name not in value and "default" in prop_r:
            value[name] = copy.deepcopy(prop_r["default"])
        if name in value:
            fill(prop, value[name], root)


def _is_valid(sub: Mapping[str, Any], value: Any, root: Mapping[str, Any]) -> bool:
    return _validator().evolve(schema=_with_defs(sub, root)).is_valid(value)


def _with_defs(sub: Mapping[str, Any], root: Mapping[str, Any]) -> dict:
    return {**sub, "$defs": root["$defs"]}
