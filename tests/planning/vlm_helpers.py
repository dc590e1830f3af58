"""A loopback chat-completions server and answers for the VLM tests (tests/planning/test_vlm*.py): the
server listens on 127.0.0.1 (port 0) in a thread of the test process; no network."""
import io
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

TOOLS = ("cloth_hanger", "umbrella", "mug_tree")          # TapePulling's candidates, in the task's order
SCISSORS_TOOLS = ("coat_hook", "treble_hook", "slatwall_hook")


def tiny_png() -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(0.4, 0.4), dpi=20)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def answer(tool="umbrella", conf=(0.2, 0.5, 0.3), tools=TOOLS, **extra) -> str:
    doc = {"tool": tool, "confidences": dict(zip(tools, conf)), "reasoning": "The crook hooks the roll.",
           "plan_sketch": ["hook the roll with the crook", "pull toward the robot"], **extra}
    return json.dumps(doc)


def completion(content: str) -> dict:
    return {"id": "chatcmpl-test", "object": "chat.completion", "created": 0, "model": "test-vlm",
            "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}],
            "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2}}


class FakeEndpoint:
    """A chat-completions server on 127.0.0.1: each POST pops the next reply (status, body, headers,
    delay in s); the last reply repeats. ``requests`` holds every request body received."""

    def __init__(self):
        self.replies, self.requests = [], []
        owner = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *a):
                pass

            def do_POST(self):
                body = self.rfile.read(int(self.headers.get("content-length", 0)))
                owner.requests.append({"path": self.path, "auth": self.headers.get("authorization"),
                                       "json": json.loads(body)})
                status, payload, headers, delay = owner.replies.pop(0) if len(owner.replies) > 1 else owner.replies[0]
                time.sleep(delay)
                data = json.dumps(payload).encode()
                try:
                    self.send_response(status)
                    self.send_header("content-type", "application/json")
                    self.send_header("content-length", str(len(data)))
                    for k, v in headers.items():
                        self.send_header(k, v)
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):   # the client gave up (timeout test)
                    pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.05},
                                       daemon=True)
        self.thread.start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.server.server_address[1]}/v1"

    def reply(self, status=200, payload=None, headers=None, delay=0.0):
        self.replies.append((status, payload, headers or {}, delay))
        return self

    def answer(self, content: str, **kw):
        return self.reply(200, completion(content), **kw)

    def close(self):
        self.server.shutdown()
        self.server.server_close()


def error_body(message, kind):
    return {"error": {"message": message, "type": kind, "code": None}}


@pytest.fixture
def server():
    """A loopback chat-completions endpoint for one test (import the fixture into the test module)."""
    s = FakeEndpoint()
    yield s
    s.close()
