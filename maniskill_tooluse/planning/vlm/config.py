"""``configs/vlm.yaml`` as one typed object, read once: the endpoint, where requests and answers are
stored, the prompt template and answer schema files, the image's size, display names, per-task text and
the paper's Table I.

Environment overrides (so that a key or an endpoint never has to be written into the repository):
``TOOLUSE_VLM_BASE_URL`` and ``TOOLUSE_VLM_MODEL`` replace ``endpoint.base_url`` / ``endpoint.model``; the
API key is read from the variable that ``endpoint.api_key_env`` names, never from a file.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

from ...config import ConfigError, ConfigNode, config_dir, load_yaml

RESPONSE_FORMATS = ("json_schema", "json_object", "none")
IMAGE_DETAILS = ("high", "low", "auto")
CLOSEUP_CENTRES = ("tool", "object", "between")
ENV_BASE_URL = "TOOLUSE_VLM_BASE_URL"
ENV_MODEL = "TOOLUSE_VLM_MODEL"


@dataclass(frozen=True)
class Endpoint:
    """An OpenAI-compatible chat-completions endpoint. ``timeout`` and ``retry_backoff`` in seconds."""

    base_url: str | None
    model: str | None
    api_key_env: str
    timeout: float
    retries: int
    retry_backoff: float
    response_format: str
    temperature: float | None
    max_completion_tokens: int | None
    image_detail: str

    @property
    def api_key(self) -> str | None:
        return os.environ.get(self.api_key_env) or None


@dataclass(frozen=True)
class Closeup:
    """The close-up panels: a square of half side ``half_size`` (m) centred on the tool's work point,
    the object's start or the point between them."""

    center: str
    half_size: float


@dataclass(frozen=True)
class TaskText:
    description: str
    closeup: Closeup


@dataclass(frozen=True)
class VLMConfig:
    endpoint: Endpoint
    logs_dir: Path
    cache_dir: Path
    prompt_file: Path
    schema_file: Path
    sum_tolerance: float
    image_px: tuple[int, int]
    image_dpi: int
    runs: int
    names: dict[str, dict[str, str]]
    tasks: dict[str, TaskText]
    paper: dict[str, dict[str, tuple[float, float]]]
    paper_model: str
    file: str = ""

    def with_endpoint(self, **changes) -> "VLMConfig":
        """A copy with endpoint fields replaced (``base_url=…``, ``model=…``, ``timeout=…``)."""
        return replace(self, endpoint=replace(self.endpoint, **changes))

    def with_storage(self, logs_dir=None, cache_dir=None) -> "VLMConfig":
        return replace(self, logs_dir=Path(logs_dir) if logs_dir is not None else self.logs_dir,
                       cache_dir=Path(cache_dir) if cache_dir is not None else self.cache_dir)

    def display(self, kind: str, name: str) -> str:
        """The paper's name of a tool, object or robot (``kind``: tools, objects, robots), else ``name``."""
        return self.names.get(kind, {}).get(name, name)

    def task(self, name: str) -> TaskText:
        if name not in self.tasks:
            raise ConfigError(self.file, f"tasks.{name}", f"is missing: the VLM prompt needs a description of {name}")
        return self.tasks[name]


def _endpoint(node: ConfigNode) -> Endpoint:
    ep = Endpoint(
        base_url=node.opt("base_url", None, str),
        model=node.opt("model", None, str),
        api_key_env=node.req("api_key_env", str),
        timeout=node.req("timeout", float, min=1e-3, dim="time"),
        retries=node.req("retries", int, min=0),
        retry_backoff=node.req("retry_backoff", float, min=0, dim="time"),
        response_format=node.req("response_format", str, choices=RESPONSE_FORMATS),
        temperature=node.opt("temperature", None, float, min=0, max=2),
        max_completion_tokens=node.opt("max_completion_tokens", None, int, min=1),
        image_detail=node.req("image_detail", str, choices=IMAGE_DETAILS),
    )
    node.done()
    env_url, env_model = os.environ.get(ENV_BASE_URL), os.environ.get(ENV_MODEL)
    return replace(ep, base_url=env_url or ep.base_url, model=env_model or ep.model)


def _names(node: ConfigNode) -> dict[str, dict[str, str]]:
    out = {}
    for kind in ("tools", "objects", "robots"):
        sub = node.node(kind)
        out[kind] = {k: sub.req(k, str) for k in sub.keys()}
        sub.done()
    node.done()
    return out


def _tasks(node: ConfigNode) -> dict[str, TaskText]:
    out = {}
    for name in node.keys():
        t = node.node(name)
        c = t.node("closeup")
        closeup = Closeup(c.req("center", str, choices=CLOSEUP_CENTRES), c.req("half_size", float, min=0.01, dim="length"))
        c.done()
        out[name] = TaskText(" ".join(t.req("description", str).split()), closeup)
        t.done()
    node.done()
    return out


def _paper(node: ConfigNode) -> tuple[str, dict]:
    model = node.req("model", str)
    table = {}
    t = node.node("table")
    for task in t.keys():
        row = t.node(task)
        table[task] = {tool: tuple(row.req(tool, "vec", length=2, min=0, max=1)) for tool in row.keys()}
        row.done()
    t.done()
    node.done()
    return model, table


def load_vlm_config(path: str | os.PathLike | None = None) -> VLMConfig:
    """``configs/vlm.yaml`` (or ``path``), validated; errors name the file and the key."""
    path = Path(path) if path is not None else config_dir() / "vlm.yaml"
    c = load_yaml(path)
    endpoint = _endpoint(c.node("endpoint"))
    st = c.node("storage")
    logs_dir, cache = Path(st.req("logs_dir", str)), Path(st.req("cache_dir", str))
    st.done()
    prompt_file = path.parent / c.req("prompt_file", str)
    if not prompt_file.is_file():
        raise c.error("prompt_file", f"no prompt template at {prompt_file}")
    a = c.node("answer")
    schema_file = path.parent / a.req("schema_file", str)
    if not schema_file.is_file():
        raise a.error("schema_file", f"no answer schema at {schema_file}")
    tol = a.req("sum_tolerance", float, min=0, max=0.5)
    a.done()
    im = c.node("image")
    px = im.req("px", "vec", length=2, min=200, max=4096)
    dpi = im.req("dpi", int, min=30, max=600)
    im.done()
    runs = c.req("runs", int, min=1)
    names = _names(c.node("names"))
    tasks = _tasks(c.node("tasks"))
    paper_model, paper = _paper(c.node("paper"))
    c.done()
    return VLMConfig(endpoint=endpoint, logs_dir=logs_dir, cache_dir=cache, prompt_file=prompt_file,
                     schema_file=schema_file, sum_tolerance=tol, image_px=(int(px[0]), int(px[1])), image_dpi=dpi,
                     runs=runs, names=names, tasks=tasks, paper=paper, paper_model=paper_model, file=str(path))
