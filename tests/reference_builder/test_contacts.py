"""Contact labels: the rule labeller, the strict reply parsers, and the LLM client against a real
HTTP server on loopback (good, malformed, slow and failing replies, and the disk cache)."""

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from reference_builder.contacts import (
    ContactLabels,
    LabelError,
    LLMLabeller,
    RuleLabeller,
    contact_prompt,
    parse_contact_reply,
    parse_hand_reply,
)
from reference_builder.prompt import parse_prompt
from zerohoi_env.skeleton import LABEL_PARTS


def test_rules_follow_handedness_and_action():
    lab = RuleLabeller().labels(parse_prompt("A man is walking forward with an umbrella in his right hand."))
    assert (lab.left_hand, lab.right_hand) == (False, True)
    assert "R_Wrist" in lab.contact and "L_Wrist" in lab.separate
    lab = RuleLabeller().labels(parse_prompt("a man is raising a wooden box above his head"))
    assert (lab.left_hand, lab.right_hand) == (True, True) and "Head" in lab.separate
    sit = RuleLabeller().labels(parse_prompt("A man gradually sits down on a chair."))
    assert sit.contact == ("Pelvis",) and not sit.left_hand and not sit.right_hand
    for labels in (lab, sit):
        assert set(labels.contact) <= set(LABEL_PARTS) and not set(labels.contact) & set(labels.separate)


def test_labels_validate_parts():
    with pytest.raises(LabelError, match="unknown body parts"):
        ContactLabels(("L_Finger",), (), True, False)
    with pytest.raises(LabelError, match="both"):
        ContactLabels(("Head",), ("Head",), True, False)


def test_parsers_are_strict():
    assert parse_contact_reply('contact:["L_Wrist", "R_Wrist"], separate:["Head"]') == (("L_Wrist", "R_Wrist"), ("Head",))
    assert parse_contact_reply("contact:[], separate:[]") == ((), ())
    assert parse_hand_reply("Left Hand: True, Right Hand: False") == (True, False)
    for bad in (
        'contact:["L_Wrist"]',
        'Sure! contact:["L_Wrist"], separate:[]',
        'contact:["Hand"], separate:[]',
        'contact:["Head"], separate:["Head"]',
    ):
        with pytest.raises(LabelError):
            parse_contact_reply(bad)
    with pytest.raises(LabelError):
        parse_hand_reply("Left Hand: yes, Right Hand: no")


def test_prompt_is_the_papers():
    text = contact_prompt("a man is playing the guitar", "guitar")
    assert text.startswith("In motion a man is playing the guitar, involving an object guitar, which body parts")
    assert 'Respond strictly in the following format: contact:["L_Wrist"], separate:["R_Elbow"].' in text


class _Server:
    """A tiny OpenAI-compatible server whose replies are scripted per request."""

    def __init__(self, script):
        self.script = list(script)
        self.requests = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_POST(self):
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                server.requests.append((self.path, body, self.headers.get("Authorization")))
                kind, payload = server.script.pop(0) if server.script else ("status", 500)
                if kind == "sleep":
                    time.sleep(payload)
                    kind, payload = "reply", 'contact:["L_Wrist"], separate:[]'
                if kind == "status":
                    self.send_response(payload)
                    self.end_headers()
                    return
                data = json.dumps({"choices": [{"message": {"role": "assistant", "content": payload}}]}).encode()
                try:
                    self.send_response(200)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the slow case: the client has already timed out and gone

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.httpd.shutdown()
        self.httpd.server_close()

    @property
    def url(self):
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"


PROMPT = parse_prompt("a man is holding a microphone in his right hand and speaking")


def test_llm_good_replies_and_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TEST_LLM_KEY", "sk-test")
    script = [("reply", 'contact:["R_Wrist"], separate:["Head", "L_Wrist"]'), ("reply", "Left Hand: False, Right Hand: True")]
    with _Server(script) as srv:
        llm = LLMLabeller(srv.url, model="m", api_key_env="TEST_LLM_KEY", cache_dir=tmp_path, timeout_s=5)
        lab = llm.labels(PROMPT)
        assert lab.contact == ("R_Wrist",) and lab.separate == ("Head", "L_Wrist")
        assert (lab.left_hand, lab.right_hand) == (False, True)
        assert srv.requests[0][0] == "/v1/chat/completions" and srv.requests[0][2] == "Bearer sk-test"
        assert srv.requests[0][1]["messages"][0]["content"] == contact_prompt(PROMPT.text, "microphone")
        # The second run is answered from the disk cache: the server sees no new request.
        again = LLMLabeller(srv.url, model="m", api_key_env="TEST_LLM_KEY", cache_dir=tmp_path).labels(PROMPT)
        assert again == lab and len(srv.requests) == 2


def test_llm_retries_malformed_then_succeeds(tmp_path):
    script = [
        ("reply", "I think the wrist."),
        ("reply", 'contact:["R_Wrist"], separate:[]'),
        ("status", 503),
        ("reply", "Left Hand: False, Right Hand: True"),
    ]
    with _Server(script) as srv:
        lab = LLMLabeller(srv.url, max_attempts=3, timeout_s=5).labels(PROMPT)
        assert lab.contact == ("R_Wrist",) and len(srv.requests) == 4


def test_llm_gives_up_quoting_the_reply():
    script = [("reply", "contact: wrists please")] * 2
    with _Server(script) as srv:
        with pytest.raises(LabelError, match="contact: wrists please"):
            LLMLabeller(srv.url, max_attempts=2, timeout_s=5).labels(PROMPT)


def test_llm_slow_server_times_out_and_is_retried():
    script = [("sleep", 1.5), ("reply", 'contact:["R_Wrist"], separate:[]'), ("reply", "Left Hand: False, Right Hand: True")]
    with _Server(script) as srv:
        lab = LLMLabeller(srv.url, max_attempts=2, timeout_s=0.5).labels(PROMPT)
        assert lab.right_hand and len(srv.requests) == 3


def test_llm_failing_server_and_bad_url():
    with _Server([("status", 500)] * 2) as srv:
        with pytest.raises(LabelError, match="HTTP 500"):
            LLMLabeller(srv.url, max_attempts=2, timeout_s=5).labels(PROMPT)
    with pytest.raises(LabelError, match="--llm-url"):
        LLMLabeller("not a url")
