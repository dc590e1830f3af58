"""One question to the VLM: the request to an OpenAI-compatible chat-completions endpoint (the ``openai``
client), its retries, the check of the answer, the record of both under ``logs/vlm/`` and the cache.

* **Cache.** A valid answer is stored as ``<cache>/<key>.json``, the key being the SHA-256 of the model,
  the run index, the prompt text, the image's SHA-256, the answer schema and the request's parameters
  (response format, temperature, token limit, image detail). The same question is then answered from
  the cache without the endpoint (a study replays offline); change the image, the prompt or the model
  and the key changes. Run indices tell the independent runs of one question apart (Table I: 5 runs).
* **Records.** Every request sent gets a folder ``<logs>/<task>/<time>-run<k>-<key>/``: ``request.json``
  (the messages, the image as a reference to ``image.png`` beside it), ``attempts.jsonl`` (one line per
  attempt: outcome, seconds), ``response.json`` (the completion as received), then ``answer.json`` or
  ``error.txt``. Answers replayed from the cache are not recorded again.
* **Errors** are one line each (:class:`VLMError`, a ``ValueError`` so the commands print it as a user
  error and exit 2): no endpoint configured, the key refused (401/403), rate limited (429) or failing
  (5xx) or silent (timeout) after the configured retries, a request the endpoint rejects (400/404), and
  an answer that does not satisfy the schema (:mod:`.answer`).
"""
from __future__ import annotations

import base64
import hashlib
import json
import os
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from .answer import Answer, AnswerError, validate
from .config import ENV_BASE_URL, ENV_MODEL, Endpoint, VLMConfig

MAX_RETRY_AFTER = 60.0
"""Longest wait (s) a server's Retry-After header may ask for before it is capped."""


class VLMError(ValueError):
    """A VLM request or answer that failed; the message is one line."""


class VLMNotConfigured(VLMError):
    pass


class VLMRequestError(VLMError):
    pass


class VLMAnswerError(VLMError):
    pass


@dataclass(frozen=True)
class Request:
    """What is asked: the task, its candidate tools (order of the answer's confidences), the prompt
    text, the image (PNG bytes) and the answer schema (expanded, without ``$``-keys)."""

    task: str
    tools: tuple[str, ...]
    prompt: str
    image: bytes
    schema: dict

    @property
    def image_sha256(self) -> str:
        return hashlib.sha256(self.image).hexdigest()


@dataclass(frozen=True)
class Reply:
    """A valid answer and where it came from (``cached``: from the cache, no request sent)."""

    answer: Answer
    model: str
    run_index: int
    key: str
    cached: bool
    record: Path | None = None
    seconds: float = 0.0


def how_to_configure(cfg: VLMConfig) -> str:
    return (f"no VLM endpoint configured: set endpoint.base_url and endpoint.model in {cfg.file} or the environment "
            f"variables {ENV_BASE_URL} and {ENV_MODEL} (e.g. {ENV_BASE_URL}=https://api.openai.com/v1 {ENV_MODEL}=gpt-5; "
            f"any OpenAI-compatible server works), and put the API key in ${cfg.endpoint.api_key_env}")


def _params(ep: Endpoint) -> dict:
    return {"response_format": ep.response_format, "temperature": ep.temperature,
            "max_completion_tokens": ep.max_completion_tokens, "image_detail": ep.image_detail}


def cache_key(request: Request, model: str, run_index: int, ep: Endpoint) -> str:
    """The cache key of one run of ``request`` to ``model`` (see the module docstring)."""
    doc = {"model": model, "run": int(run_index), "prompt": request.prompt, "image_sha256": request.image_sha256,
           "schema": request.schema, "params": _params(ep)}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def messages(request: Request, ep: Endpoint, image_url: str | None = None) -> list[dict]:
    """The chat messages: one user message with the prompt text and the image (a data URL unless
    ``image_url`` is given, as in the records)."""
    url = image_url or "data:image/png;base64," + base64.b64encode(request.image).decode()
    return [{"role": "user", "content": [{"type": "text", "text": request.prompt},
                                         {"type": "image_url", "image_url": {"url": url, "detail": ep.image_detail}}]}]


def _create_kwargs(request: Request, ep: Endpoint) -> dict:
    kw = {}
    if ep.response_format == "json_schema":
        kw["response_format"] = {"type": "json_schema",
                                 "json_schema": {"name": "tool_choice", "schema": request.schema, "strict": True}}
    elif ep.response_format == "json_object":
        kw["response_format"] = {"type": "json_object"}
    if ep.temperature is not None:
        kw["temperature"] = ep.temperature
    if ep.max_completion_tokens is not None:
        kw["max_completion_tokens"] = ep.max_completion_tokens
    return kw


def _write_json(path: Path, value) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(value, indent=2, default=str) + "\n")
    os.replace(tmp, path)


def _from_cache(path: Path, request: Request, cfg: VLMConfig, model: str, run_index: int, key: str) -> Reply | None:
    try:
        doc = json.loads(path.read_text())
        answer = validate(doc["content"], request.schema, list(request.tools), cfg.sum_tolerance)
    except (OSError, ValueError, KeyError):
        return None   # unreadable or no longer valid: asked again
    return Reply(answer, model, run_index, key, cached=True, seconds=float(doc.get("seconds", 0.0)))


def _retry_after(exc) -> float | None:
    headers = getattr(getattr(exc, "response", None), "headers", None) or {}
    for name, scale in (("retry-after-ms", 1e-3), ("retry-after", 1.0)):
        v = headers.get(name)
        if v is not None:
            try:
                return min(float(v) * scale, MAX_RETRY_AFTER)
            except ValueError:
                return None
    return None


def _status_message(exc) -> str:
    msg = getattr(exc, "message", None) or str(exc)
    body = getattr(exc, "body", None)
    if isinstance(body, dict):
        inner = body.get("error", body)
        msg = inner.get("message", msg) if isinstance(inner, dict) else str(inner)
    return " ".join(str(msg).split())[:200]


def _send(client, request: Request, ep: Endpoint, record: Path):
    """The completion, after up to ``ep.retries`` retries of transient failures; VLMRequestError else."""
    import openai

    where = f"VLM endpoint {ep.base_url} (model {ep.model})"
    attempts = ep.retries + 1
    wait = ep.retry_backoff
    last = None
    for attempt in range(1, attempts + 1):
        t0 = time.perf_counter()
        outcome, retry, delay = None, False, None
        try:
            completion = client.chat.completions.create(model=ep.model, messages=messages(request, ep),
                                                        **_create_kwargs(request, ep))
            _log_attempt(record, attempt, "ok", t0)
            return completion
        except openai.APITimeoutError:
            outcome, retry = f"no answer within {ep.timeout:g} s", True
            last = f"{where} gave no answer within {ep.timeout:g} s (endpoint.timeout)"
        except openai.APIConnectionError as e:
            outcome, retry = f"connection failed: {e}", True
            last = f"cannot reach the {where}: {' '.join(str(e).split())}"
        except (openai.AuthenticationError, openai.PermissionDeniedError) as e:
            _log_attempt(record, attempt, f"HTTP {e.status_code}: {_status_message(e)}", t0)
            key = "is not set" if not ep.api_key else "was refused"
            raise VLMRequestError(f"{where} refused the request (HTTP {e.status_code}: {_status_message(e)}); "
                                  f"the API key in ${ep.api_key_env} {key}") from None
        except openai.RateLimitError as e:
            outcome, retry, delay = f"HTTP 429: {_status_message(e)}", True, _retry_after(e)
            last = f"{where} is rate limiting (HTTP 429: {_status_message(e)})"
        except openai.InternalServerError as e:
            outcome, retry, delay = f"HTTP {e.status_code}: {_status_message(e)}", True, _retry_after(e)
            last = f"{where} failed (HTTP {e.status_code}: {_status_message(e)})"
        except openai.APIStatusError as e:
            _log_attempt(record, attempt, f"HTTP {e.status_code}: {_status_message(e)}", t0)
            hint = (" (if it does not accept the answer schema, set endpoint.response_format to json_object or none)"
                    if e.status_code == 400 and ep.response_format != "none" else "")
            raise VLMRequestError(f"{where} rejected the request (HTTP {e.status_code}: {_status_message(e)}){hint}") from None
        except openai.OpenAIError as e:
            _log_attempt(record, attempt, f"{type(e).__name__}: {e}", t0)
            raise VLMRequestError(f"{where}: {type(e).__name__}: {' '.join(str(e).split())[:200]}") from None
        _log_attempt(record, attempt, outcome, t0)
        if retry and attempt < attempts:
            time.sleep(delay if delay is not None else wait)
            wait *= 2
    raise VLMRequestError(f"{last}, after {attempts} attempt{'s' if attempts > 1 else ''} (endpoint.retries = "
                          f"{ep.retries}); the attempts are in {record}")


def _log_attempt(record: Path, attempt: int, outcome: str, t0: float) -> None:
    line = {"attempt": attempt, "outcome": outcome, "seconds": round(time.perf_counter() - t0, 3),
            "time": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    with open(record / "attempts.jsonl", "a") as f:
        f.write(json.dumps(line) + "\n")


def ask(request: Request, cfg: VLMConfig, run_index: int = 0, *, offline: bool = False) -> Reply:
    """Run ``run_index`` of ``request``: from the cache if it holds it, else sent to the endpoint (unless
    ``offline``), recorded, checked and cached. Raises :class:`VLMError` (one line) on any failure."""
    ep = cfg.endpoint
    if not ep.model:
        raise VLMNotConfigured(how_to_configure(cfg))
    key = cache_key(request, ep.model, run_index, ep)
    cache_file = cfg.cache_dir / f"{key}.json"
    if cache_file.is_file():
        reply = _from_cache(cache_file, request, cfg, ep.model, run_index, key)
        if reply is not None:
            return reply
    if offline:
        raise VLMNotConfigured(f"run {run_index} of {request.task} (model {ep.model}) is not in the cache "
                               f"{cfg.cache_dir} and --offline sends no request")
    if not ep.base_url:
        raise VLMNotConfigured(how_to_configure(cfg))
    import openai

    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    record = cfg.logs_dir / request.task / f"{stamp}-run{run_index}-{key[:10]}"
    record.mkdir(parents=True, exist_ok=True)
    (record / "image.png").write_bytes(request.image)
    _write_json(record / "request.json", {
        "task": request.task, "model": ep.model, "base_url": ep.base_url, "run_index": run_index, "key": key,
        "image_sha256": request.image_sha256, "params": _params(ep), **_create_kwargs(request, ep),
        "messages": messages(request, ep, image_url=f"image.png (sha256 {request.image_sha256})")})
    client = openai.OpenAI(base_url=ep.base_url, api_key=ep.api_key or "unset", timeout=ep.timeout, max_retries=0)
    t0 = time.perf_counter()
    completion = _send(client, request, ep, record)
    seconds = time.perf_counter() - t0
    raw = completion.model_dump() if hasattr(completion, "model_dump") else completion
    _write_json(record / "response.json", raw)
    where = f"the answer of {ep.model} to {request.task} run {run_index}"
    try:
        choices = raw.get("choices") or []
        if not choices:
            raise AnswerError("the response has no choices")
        message = choices[0].get("message") or {}
        content = message.get("content")
        if content is None and message.get("refusal"):
            raise AnswerError(f"the model refused: {' '.join(str(message['refusal']).split())[:120]}")
        if choices[0].get("finish_reason") == "length" and content:
            try:
                answer = validate(content, request.schema, list(request.tools), cfg.sum_tolerance)
            except AnswerError as e:
                raise AnswerError(f"{e} (the answer was cut at the token limit)") from None
        else:
            answer = validate(content, request.schema, list(request.tools), cfg.sum_tolerance)
    except AnswerError as e:
        (record / "error.txt").write_text(f"{e}\n")
        raise VLMAnswerError(f"{where} is not valid: {e}; stored in {record}") from None
    _write_json(record / "answer.json", answer.to_json())
    cfg.cache_dir.mkdir(parents=True, exist_ok=True)
    _write_json(cache_file, {"key": key, "task": request.task, "model": ep.model, "base_url": ep.base_url,
                             "run_index": run_index, "image_sha256": request.image_sha256, "params": _params(ep),
                             "content": content, "answer": answer.to_json(), "seconds": seconds,
                             "record": str(record), "response": raw})
    return Reply(answer, ep.model, run_index, key, cached=False, record=record, seconds=seconds)
