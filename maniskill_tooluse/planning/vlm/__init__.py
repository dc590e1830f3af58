"""The VLM baseline (paper §VII-A, Table I): a vision-language model behind an OpenAI-compatible
endpoint chooses the tool from a drawn image of the scene and a text; the planner then plans that tool
as NoRob does (β = 0). See docs/vlm.md.

Rooms: :mod:`.config` (``configs/vlm.yaml``), :mod:`.scene` (the image), :mod:`.prompt` (the text),
:mod:`.answer` (schema and check), :mod:`.client` (request, retries, records, cache), :mod:`.select`
(one run, a study of runs), :mod:`.report` (Table I as text and Markdown), :mod:`.cli` (``tooluse-vlm``).
"""
from .answer import Answer, AnswerError
from .client import Reply, Request, VLMAnswerError, VLMError, VLMNotConfigured, VLMRequestError, ask
from .config import VLMConfig, load_vlm_config
from .report import format_table, table_markdown
from .select import PLANNER_METHOD, build_request, select_tool, table_rows, vlm_selection

METHOD = "vlm"

__all__ = ["METHOD", "PLANNER_METHOD", "Answer", "AnswerError", "Reply", "Request", "VLMAnswerError", "VLMConfig",
           "VLMError", "VLMNotConfigured", "VLMRequestError", "ask", "build_request", "load_vlm_config",
           "format_table", "select_tool", "table_markdown", "table_rows", "vlm_selection"]
