"""The VLM baseline against a loopback server that speaks the chat-completions protocol: good answers,
malformed ones, timeouts, HTTP 401 and 429, the cache replaying without the server; the prompt, the
answer schema and the image; the command line's exit codes and single error lines. No network: the
server listens on 127.0.0.1 (port 0) in a thread of the test process."""
import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from maniskill_tooluse.config import ConfigError
from maniskill_tooluse.planning.vlm import (Request, VLMAnswerError, VLMNotConfigured, VLMRequestError, ask,
                                            load_vlm_config, vlm_selection)
from maniskill_tooluse.planning.vlm.answer import AnswerError, load_schema, strip_meta, validate
from vlm_helpers import TOOLS, answer, error_body, server, tiny_png  # noqa: F401  (server: a fixture)

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def cfg(tmp_path, monkeypatch):
    for var in ("TOOLUSE_VLM_BASE_URL", "TOOLUSE_VLM_MODEL"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("OPENAI_API_KEY", "sk-test")
    c = load_vlm_config().with_storage(tmp_path / "logs", tmp_path / "cache")
    return c.with_endpoint(model="test-vlm", timeout=5.0, retries=2, retry_backoff=0.01)


@pytest.fixture(scope="module")
def request_():
    cfg = load_vlm_config()
    schema = strip_meta(load_schema(cfg.schema_file, list(TOOLS)))
    return Request("TapePulling", TOOLS, "Which tool? Answer in JSON.", tiny_png(), schema)


def one_line(exc) -> str:
    msg = str(exc)
    assert "\n" not in msg and msg.strip() == msg and msg
    return msg


# --- the exchange -------------------------------------------------------------------------------
def test_good_answer_is_recorded_cached_and_replayed_without_the_server(server, cfg, request_):
    cfg = cfg.with_endpoint(base_url=server.url)
    server.answer(answer())
    reply = ask(request_, cfg, run_index=0)
    assert not reply.cached and reply.answer.tool == "umbrella"
    assert reply.answer.confidences == {"cloth_hanger": 0.2, "umbrella": 0.5, "mug_tree": 0.3}
    assert reply.answer.plan_sketch == ("hook the roll with the crook", "pull toward the robot")
    sent = server.requests[0]
    assert sent["path"] == "/v1/chat/completions" and sent["auth"] == "Bearer sk-test"
    assert sent["json"]["model"] == "test-vlm"
    text, image = sent["json"]["messages"][0]["content"]
    assert text == {"type": "text", "text": request_.prompt}
    assert image["image_url"]["url"].startswith("data:image/png;base64,")
    assert sent["json"]["response_format"]["json_schema"]["schema"]["properties"]["tool"]["enum"] == list(TOOLS)
    # the record: request (image beside it), attempts, response, answer
    record = reply.record
    assert {p.name for p in record.iterdir()} == {"request.json", "image.png", "attempts.jsonl", "response.json",
                                                  "answer.json"}
    assert (record / "image.png").read_bytes() == request_.image
    assert "base64" not in (record / "request.json").read_text()
    assert json.loads((record / "answer.json").read_text())["tool"] == "umbrella"
    # the server goes away: the same run replays from the cache, offline too; another run index is a miss
    server.close()
    again = ask(request_, cfg, run_index=0)
    assert again.cached and again.answer == reply.answer and again.key == reply.key
    assert ask(request_, cfg.with_endpoint(base_url=None), 0, offline=True).cached
    with pytest.raises(VLMNotConfigured, match="run 1 of TapePulling .* is not in the cache"):
        ask(request_, cfg, run_index=1, offline=True)
    # the key follows the image, the prompt and the model
    other = Request(request_.task, request_.tools, request_.prompt + " ", request_.image, request_.schema)
    with pytest.raises(VLMNotConfigured):
        ask(other, cfg, 0, offline=True)
    with pytest.raises(VLMNotConfigured):
        ask(request_, cfg.with_endpoint(model="another"), 0, offline=True)


@pytest.mark.parametrize("content,message", [
    ("I would pick the umbrella.", "is not JSON (Expecting value at line 1 column 1); it begins 'I would pick"),
    (answer(tool="spoon"), "tool is 'spoon', not one of cloth_hanger, umbrella, mug_tree"),
    (answer(conf=(0.2, 0.3, 0.3)), "the confidences sum to 0.8, not 1 (tolerance 0.02)"),
    (answer(conf=(0.2, 1.5, -0.7)), "confidences.umbrella is 1.5, above the maximum 1"),
    (json.dumps({"tool": "umbrella", "confidences": {"umbrella": 1.0}, "reasoning": "r", "plan_sketch": ["p"]}),
     "confidences.cloth_hanger is missing"),
    (answer(extra_key=1), "answer has the unexpected key 'extra_key'"),
    (answer(plan_sketch="just pull"), "plan_sketch must be an array"),
])
def test_malformed_answer_is_one_clear_line_and_not_cached(server, cfg, request_, content, message):
    cfg = cfg.with_endpoint(base_url=server.url)
    server.answer(content)
    with pytest.raises(VLMAnswerError) as e:
        ask(request_, cfg, run_index=3)
    msg = one_line(e.value)
    assert msg.startswith("the answer of test-vlm to TapePulling run 3 is not valid: ")
    assert message in msg
    record = Path(msg.rsplit("stored in ", 1)[1])
    assert (record / "error.txt").is_file() and (record / "response.json").is_file()
    assert not cfg.cache_dir.exists() or not list(cfg.cache_dir.iterdir())
    assert len(server.requests) == 1        # an answer is not asked again


def test_timeout_is_retried_then_one_line(server, cfg, request_):
    cfg = cfg.with_endpoint(base_url=server.url, timeout=0.3, retries=1)
    server.answer(answer(), delay=1.5)
    t0 = time.perf_counter()
    with pytest.raises(VLMRequestError) as e:
        ask(request_, cfg, 0)
    assert time.perf_counter() - t0 < 3.0
    msg = one_line(e.value)
    assert "gave no answer within 0.3 s (endpoint.timeout), after 2 attempts" in msg
    record = Path(msg.rsplit("the attempts are in ", 1)[1])
    assert len((record / "attempts.jsonl").read_text().splitlines()) == 2


def test_http_401_is_not_retried(server, cfg, request_):
    cfg = cfg.with_endpoint(base_url=server.url)
    server.reply(401, error_body("Incorrect API key provided", "invalid_request_error"))
    with pytest.raises(VLMRequestError) as e:
        ask(request_, cfg, 0)
    msg = one_line(e.value)
    assert "refused the request (HTTP 401: Incorrect API key provided); the API key in $OPENAI_API_KEY was refused" in msg
    assert len(server.requests) == 1


def test_http_429_is_retried_and_may_recover(server, cfg, request_):
    cfg = cfg.with_endpoint(base_url=server.url, retries=2)
    busy = error_body("Rate limit reached", "rate_limit_error")
    server.reply(429, busy, {"retry-after-ms": "10"}).reply(429, busy).answer(answer())
    reply = ask(request_, cfg, 0)
    assert reply.answer.tool == "umbrella" and len(server.requests) == 3
    lines = (reply.record / "attempts.jsonl").read_text().splitlines()
    assert [json.loads(x)["outcome"] for x in lines] == ["HTTP 429: Rate limit reached"] * 2 + ["ok"]


def test_http_429_after_the_retries_is_one_line(server, cfg, request_):
    cfg = cfg.with_endpoint(base_url=server.url, retries=2)
    server.reply(429, error_body("Rate limit reached", "rate_limit_error"), {"retry-after-ms": "10"})
    with pytest.raises(VLMRequestError) as e:
        ask(request_, cfg, 0)
    msg = one_line(e.value)
    assert "is rate limiting (HTTP 429: Rate limit reached), after 3 attempts (endpoint.retries = 2)" in msg
    assert len(server.requests) == 3


def test_no_endpoint_says_how_to_configure_one(cfg, request_):
    for c in (cfg.with_endpoint(model=None), cfg.with_endpoint(base_url=None)):
        with pytest.raises(VLMNotConfigured) as e:
            ask(request_, c, 0)
        msg = one_line(e.value)
        assert "no VLM endpoint configured" in msg and "TOOLUSE_VLM_BASE_URL" in msg and "$OPENAI_API_KEY" in msg


def test_selection_summarizes_runs_like_the_planner_studies(server, cfg, request_):
    cfg = cfg.with_endpoint(base_url=server.url)
    server.answer(answer("umbrella", (0.2, 0.5, 0.3))).answer(answer("cloth_hanger", (0.5, 0.4, 0.1))).answer(
        answer("umbrella", (0.2, 0.6, 0.2)))
    sel = vlm_selection("TapePulling", 3, seed=4, cfg=cfg, request=request_)
    assert [r["seed"] for r in sel["runs"]] == [4, 5, 6]
    assert sel["frequency"] == {"cloth_hanger": 1, "umbrella": 2, "mug_tree": 0, "none feasible": 0}
    assert sel["chosen"] == "umbrella" and sel["plan_seed"] == 4 and sel["highest_mean"] == "umbrella"
    assert sel["confidence"]["umbrella"]["mean"] == pytest.approx(0.5)
    assert sel["confidence"]["umbrella"]["std"] == pytest.approx(0.0816, abs=1e-3)
    assert sel["planner_method"] == "norob"


# --- the answer schema ----------------------------------------------------------------------------
def test_schema_in_configs_expands_per_task_and_checks_fenced_answers(request_):
    cfg = load_vlm_config()
    schema = load_schema(cfg.schema_file, ["a", "b"])
    assert schema["properties"]["tool"]["enum"] == ["a", "b"]
    assert schema["properties"]["confidences"]["required"] == ["a", "b"]
    assert set(schema["properties"]["confidences"]["properties"]) == {"a", "b"}
    assert "$schema" not in strip_meta(schema)
    fenced = "```json\n" + answer() + "\n```"
    assert validate(fenced, request_.schema, list(TOOLS), 0.02).tool == "umbrella"
    assert validate(answer(conf=(0.33, 0.34, 0.32)), request_.schema, list(TOOLS), 0.02).tool == "umbrella"
    with pytest.raises(AnswerError, match="reasoning is blank"):
        validate(answer(reasoning="  "), request_.schema, list(TOOLS), 0.02)
    with pytest.raises(AnswerError, match="the answer is empty"):
        validate("", request_.schema, list(TOOLS), 0.02)


def test_config_errors_name_the_key(tmp_path):
    text = (ROOT / "configs" / "vlm.yaml").read_text().replace("response_format: json_schema", "response_format: xml")
    for name in ("vlm_prompt.md", "vlm_answer.schema.json"):
        (tmp_path / name).write_text((ROOT / "configs" / name).read_text())
    (tmp_path / "vlm.yaml").write_text(text)
    with pytest.raises(ConfigError, match="key 'endpoint.response_format': 'xml' is not allowed"):
        load_vlm_config(tmp_path / "vlm.yaml")


# --- the prompt and the image ---------------------------------------------------------------------
@pytest.mark.parametrize("task", ["TapePulling", "FishScooping", "ScissorsHanging"])
def test_prompt_is_filled_from_the_task_configs(task):
    from maniskill_tooluse.planning.vlm.prompt import build_prompt
    from maniskill_tooluse.planning.vlm.scene import load_scene

    cfg = load_vlm_config()
    scene = load_scene(task)
    p = build_prompt(scene, cfg)
    assert "${" not in p.text and "<!--" not in p.text
    for t in scene.spec.tools:
        assert f"- {t} (the paper's \"{cfg.display('tools', t)}\")" in p.text
    assert "Minimum Escape Energy" in p.text and "plan_sketch" in p.text
    assert "secured by the shovel" not in p.text     # the paper's example would give FishScooping away
    assert p.schema["properties"]["tool"]["enum"] == scene.spec.tools


def test_task_description_references_must_exist(tmp_path):
    from maniskill_tooluse.planning.vlm.prompt import task_references

    spec = ROOT / "configs" / "tasks" / "tape_pulling.yaml"
    assert task_references(spec, "x <= ${goal.x_max}, ${scene.object_start.x}") == {"goal.x_max": "0.45 m",
                                                                                  "scene.object_start.x": "0.72"}
    with pytest.raises(ConfigError, match="goal.nope"):
        task_references(spec, "${goal.nope}")


@pytest.mark.parametrize("task", [pytest.param("TapePulling", marks=pytest.mark.slow),
                                  pytest.param("FishScooping", marks=pytest.mark.slow), "ScissorsHanging"])
def test_committed_scene_image_is_what_the_model_sees(task):
    import matplotlib.image as mpimg

    from maniskill_tooluse.planning.vlm.scene import draw_scene, load_scene

    cfg = load_vlm_config()
    png = draw_scene(load_scene(task), cfg)
    assert mpimg.imread(io.BytesIO(png)).shape[:2] == (cfg.image_px[1], cfg.image_px[0])
    committed = ROOT / "reports" / task / "vlm_scene.png"
    assert committed.is_file() and committed.read_bytes() == png, (
        f"{committed} is not the image drawn now (geometry or drawing changed?): "
        f"tooluse-vlm --task {task} --draw-only writes it again")


# --- the command line -----------------------------------------------------------------------------
def run_cli(args, tmp_path, extra_env=None):
    env = {k: v for k, v in os.environ.items() if not k.startswith("TOOLUSE_VLM_")}
    env.update({"PYTHONPATH": str(ROOT), "OPENAI_API_KEY": "sk-test", **(extra_env or {})})
    image = tmp_path / "tiny.png"
    image.write_bytes(tiny_png())
    cmd = [sys.executable, "-m", "maniskill_tooluse.planning.vlm.cli", "--task", "TapePulling", "--image", str(image),
           "--out", str(tmp_path / "reports"), "--logs-dir", str(tmp_path / "logs"),
           "--cache-dir", str(tmp_path / "cache"), *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120)


def test_cli_without_endpoint_exits_2_with_one_line(tmp_path):
    r = run_cli([], tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tooluse-vlm: error: no VLM endpoint configured: set "
                                                   "endpoint.base_url and endpoint.model")


def test_cli_http_errors_exit_2_with_one_line(server, tmp_path):
    server.reply(401, error_body("Incorrect API key provided", "invalid_request_error"))
    r = run_cli(["--base-url", server.url, "--model", "test-vlm"], tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "HTTP 401: Incorrect API key provided" in lines[0], r.stderr
    server.replies.clear()
    server.answer("not json at all")
    r = run_cli(["--base-url", server.url, "--model", "test-vlm"], tmp_path)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "is not JSON" in lines[0], r.stderr


def test_cli_prints_table_one_and_replays_offline(server, tmp_path):
    server.answer(answer("umbrella", (0.40, 0.45, 0.15))).answer(answer("umbrella", (0.42, 0.47, 0.11)))
    r = run_cli(["--base-url", server.url, "--model", "test-vlm", "--runs", "2"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "umbrella        0.46 ± 0.01 *  0.46 ± 0.17 *" in r.stdout
    assert "mug_tree        0.13 ± 0.02    0.13 ± 0.03" in r.stdout
    assert "chosen per run  0: umbrella, 1: umbrella" in r.stdout
    out = tmp_path / "reports" / "TapePulling"
    assert {"vlm.md", "vlm_scene.png", "vlm_prompt.md"} <= {p.name for p in out.iterdir()}
    assert "| umbrella | **0.46 ± 0.01** | 0.46 ± 0.17 |" in (out / "vlm.md").read_text()
    server.close()
    r = run_cli(["--model", "test-vlm", "--runs", "2", "--offline"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "chosen per run  0: umbrella (cached), 1: umbrella (cached)" in r.stdout


@pytest.mark.parametrize("case,expected", [
    ("429", "is rate limiting (HTTP 429: Rate limit reached), after 2 attempts"),
    ("timeout", "gave no answer within 0.3 s (endpoint.timeout), after 1 attempt"),
    ("unknown tool", "tool is 'spoon', not one of cloth_hanger, umbrella, mug_tree"),
    ("sum", "the confidences sum to 0.5, not 1"),
])
def test_cli_failures_are_one_line_in_process(case, expected, server, tmp_path, monkeypatch, capsys):
    """The same command in this process (no interpreter start-up): exit 2 and one stderr line."""
    from maniskill_tooluse.planning.vlm.cli import main

    for var in ("TOOLUSE_VLM_BASE_URL", "TOOLUSE_VLM_MODEL"):
        monkeypatch.delenv(var, raising=False)
    if case == "429":
        server.reply(429, error_body("Rate limit reached", "rate_limit_error"), {"retry-after-ms": "10"})
    elif case == "timeout":
        server.answer(answer(), delay=1.0)
    else:
        server.answer(answer(tool="spoon") if case == "unknown tool" else answer(conf=(0.1, 0.2, 0.2)))
    image = tmp_path / "tiny.png"
    image.write_bytes(tiny_png())
    code = main(["--task", "TapePulling", "--image", str(image), "--base-url", server.url, "--model", "test-vlm",
                 "--retries", "1" if case == "429" else "0", "--timeout", "0.3", "--out", str(tmp_path / "r"),
                 "--logs-dir", str(tmp_path / "logs"), "--cache-dir", str(tmp_path / "cache")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("tooluse-vlm: error: ") and expected in err[0], err


@pytest.mark.parametrize("argv,expected", [
    (["--runs", "0"], "--runs must be at least 1, got 0"),
    (["--runs", "5000"], "--runs must be at most 1000"),
    (["--retries", "-1"], "--retries must be at least 0, got -1"),
    (["--retries", "11"], "--retries must be at most 10"),
    (["--timeout", "0"], "--timeout must be above 0 s"),
    (["--timeout", "nan"], "--timeout must be a finite number"),
    (["--timeout", "7200"], "--timeout must be at most 3600 s"),
])
def test_cli_bounds_are_the_argument_layers(argv, expected, tmp_path, capsys):
    from maniskill_tooluse.planning.vlm.cli import main

    assert main(["--task", "tape_pulling", *argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("tooluse-vlm: error: ") and expected in err[0], err
    assert not any(tmp_path.iterdir())
