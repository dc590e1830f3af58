"""The VLM's answer: the schema of ``configs/vlm_answer.schema.json`` expanded for a task's candidate
tools, and the check of an answer against it.

The schema file is plain JSON Schema with two placeholders: a list ``["$CANDIDATES"]`` stands for the
candidate identifiers and a ``"$CANDIDATE"`` key of a ``properties`` map for one entry per candidate.
The check implements the keywords the file uses (``type``, ``enum``, ``required``, ``properties``,
``additionalProperties``, ``minimum``, ``maximum``, ``items``, ``minItems``) and then the rules JSON
Schema cannot state: the confidences sum to 1 within a tolerance, and no reasoning or plan step is
blank. A failed check is one :class:`AnswerError` line naming the first offending field.
"""
from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass
from pathlib import Path

from ...config import ConfigError

CANDIDATES = "$CANDIDATES"
CANDIDATE = "$CANDIDATE"
ANSWER_KEYS = ("tool", "confidences", "reasoning", "plan_sketch")
_TYPES = {"object": dict, "array": list, "string": str, "boolean": bool}


class AnswerError(ValueError):
    """The model's answer does not satisfy the schema (the message is one line)."""


@dataclass(frozen=True)
class Answer:
    """A valid answer: the chosen tool, a confidence in [0, 1] per candidate (candidate order), the
    reasoning and the plan sketch (ordered steps)."""

    tool: str
    confidences: dict[str, float]
    reasoning: str
    plan_sketch: tuple[str, ...]

    @property
    def chosen_is_most_confident(self) -> bool:
        """Whether the chosen tool has the highest confidence (ties count); reported, not enforced."""
        return self.confidences[self.tool] >= max(self.confidences.values())

    def to_json(self) -> dict:
        return {"tool": self.tool, "confidences": dict(self.confidences), "reasoning": self.reasoning,
                "plan_sketch": list(self.plan_sketch)}


def expand_schema(schema, tools: list[str]):
    """The schema with the candidate placeholders replaced by ``tools``."""
    if isinstance(schema, list):
        return list(tools) if schema == [CANDIDATES] else [expand_schema(x, tools) for x in schema]
    if not isinstance(schema, dict):
        return schema
    out = {}
    for k, v in schema.items():
        if k == "properties" and isinstance(v, dict) and CANDIDATE in v:
            out[k] = {t: copy.deepcopy(expand_schema(v[CANDIDATE], tools)) for t in tools}
        else:
            out[k] = expand_schema(v, tools)
    return out


def strip_meta(schema):
    """The schema without ``$``-keys (``$schema``, ``$comment``), as sent to the endpoint."""
    if isinstance(schema, dict):
        return {k: strip_meta(v) for k, v in schema.items() if not k.startswith("$")}
    if isinstance(schema, list):
        return [strip_meta(x) for x in schema]
    return schema


def load_schema(path: str | Path, tools: list[str]) -> dict:
    """The answer schema of ``path`` expanded for ``tools`` (with its ``$``-keys)."""
    path = Path(path)
    try:
        raw = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ConfigError(path, "", f"is not valid JSON: {e}") from None
    if not isinstance(raw, dict) or raw.get("type") != "object":
        raise ConfigError(path, "type", "the answer schema must describe a JSON object")
    text = json.dumps(raw)
    if CANDIDATES not in text or CANDIDATE not in text.replace(CANDIDATES, ""):
        raise ConfigError(path, "", f"needs the placeholders {CANDIDATES!r} (tool enum) and {CANDIDATE!r} "
                                    "(one confidence per tool)")
    missing = [k for k in ANSWER_KEYS if k not in raw.get("required", [])]
    if missing:
        raise ConfigError(path, "required", f"must list {', '.join(ANSWER_KEYS)} (the code reads them); "
                                            f"missing: {', '.join(missing)}")
    return expand_schema(raw, tools)


def _check(value, schema: dict, where: str) -> None:
    kind = schema.get("type")
    if kind is not None:
        if kind in ("number", "integer"):
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            ok = ok and (kind == "number" or float(value).is_integer())
        else:
            ok = isinstance(value, _TYPES[kind])
        if not ok:
            raise AnswerError(f"{where} must be {'an' if kind[0] in 'aeio' else 'a'} {kind}, got {_show(value)}")
    if "enum" in schema and value not in schema["enum"]:
        raise AnswerError(f"{where} is {_show(value)}, not one of {', '.join(map(str, schema['enum']))}")
    if "minimum" in schema and value < schema["minimum"]:
        raise AnswerError(f"{where} is {value}, below the minimum {schema['minimum']}")
    if "maximum" in schema and value > schema["maximum"]:
        raise AnswerError(f"{where} is {value}, above the maximum {schema['maximum']}")
    if isinstance(value, dict):
        props = schema.get("properties", {})
        for k in schema.get("required", []):
            if k not in value:
                raise AnswerError(f"{_join(where, k)} is missing")
        if schema.get("additionalProperties") is False:
            extra = [k for k in value if k not in props]
            if extra:
                raise AnswerError(f"{where} has the unexpected key {extra[0]!r} (expected: {', '.join(props)})")
        for k, sub in props.items():
            if k in value:
                _check(value[k], sub, _join(where, k))
    if isinstance(value, list):
        if len(value) < schema.get("minItems", 0):
            raise AnswerError(f"{where} needs at least {schema['minItems']} item(s), got {len(value)}")
        if "items" in schema:
            for i, x in enumerate(value):
                _check(x, schema["items"], f"{where}[{i}]")


def _join(where: str, key: str) -> str:
    return key if where == "answer" else f"{where}.{key}"


def _show(value) -> str:
    s = json.dumps(value) if not isinstance(value, str) else repr(value)
    return s if len(s) <= 40 else s[:37] + "..."


def parse_json(content: str | None):
    """The JSON value of a message's content; one enclosing Markdown code fence is allowed."""
    if content is None or not content.strip():
        raise AnswerError("the answer is empty")
    text = content.strip()
    if text.startswith("```"):
        lines = text.splitlines()
        if len(lines) >= 2 and lines[-1].strip() == "```":
            text = "\n".join(lines[1:-1])
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        head = " ".join(content.split())[:60]
        raise AnswerError(f"the answer is not JSON ({e.msg} at line {e.lineno} column {e.colno}); "
                          f"it begins {head!r}") from None


def validate(content: str | None, schema: dict, tools: list[str], sum_tolerance: float) -> Answer:
    """The :class:`Answer` in a message's content, or :class:`AnswerError` (one line)."""
    value = parse_json(content)
    _check(value, schema, "answer")
    conf = {t: float(value["confidences"][t]) for t in tools}
    total = sum(conf.values())
    if abs(total - 1.0) > sum_tolerance:
        raise AnswerError(f"the confidences sum to {total:.3g}, not 1 (tolerance {sum_tolerance:g}): "
                          + ", ".join(f"{t} {c:g}" for t, c in conf.items()))
    if not value["reasoning"].strip():
        raise AnswerError("reasoning is blank")
    steps = tuple(s.strip() for s in value["plan_sketch"])
    if not all(steps):
        raise AnswerError(f"plan_sketch[{steps.index('')}] is blank")
    return Answer(value["tool"], conf, value["reasoning"].strip(), steps)
