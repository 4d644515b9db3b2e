"""Contact labels: which of the paper's 17 parts stay in contact with the object, which never touch
it, and whether each hand holds it (appendix, "Text Prompt for LLM").

Two backends behind one protocol, ``labels(parsed) -> ContactLabels``:

- :class:`RuleLabeller` (offline default): a lexicon of actions and objects, with handedness
  taken from the prompt.
- :class:`LLMLabeller`: any OpenAI-compatible chat endpoint, sent the paper's two prompts verbatim
  and parsed strictly; malformed replies are retried a bounded number of times and then refused
  with the reply quoted. Valid replies are cached on disk by the hash of the request.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

from reference_builder.prompt import ParsedPrompt
from zerohoi_env.io import atomic_write_text
from zerohoi_env.skeleton import LABEL_PARTS


class LabelError(ValueError):
    """Contact labels that are invalid, or an LLM that gave no valid labels."""


@dataclass(frozen=True)
class ContactLabels:
    contact: tuple[str, ...]
    separate: tuple[str, ...]
    left_hand: bool
    right_hand: bool
    backend: str = "rules"
    details: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        for name, parts in (("contact", self.contact), ("separate", self.separate)):
            unknown = [p for p in parts if p not in LABEL_PARTS]
            if unknown:
                raise LabelError(f"{name} names unknown body parts {unknown}; the parts are {', '.join(LABEL_PARTS)}")
            if len(set(parts)) != len(parts):
                raise LabelError(f"{name} lists a part twice: {list(parts)}")
        both = sorted(set(self.contact) & set(self.separate))
        if both:
            raise LabelError(f"parts in both contact and separate: {both}")

    @property
    def hand_contact(self) -> dict[str, bool]:
        return {"left": bool(self.left_hand), "right": bool(self.right_hand)}


# ----------------------------------------------------------------------------------- rule labeller

_DEFAULT_HANDS: dict[str, str] = {
    "lift": "both",
    "raise": "both",
    "carry": "both",
    "hold": "both",
    "play": "both",
    "photo": "both",
    "mop": "both",
    "bounce": "right",
    "speak": "right",
    "wave": "right",
    "walk": "right",
    "sit": "none",
    "stand_up": "none",
}
SEATED_ACTIONS = ("sit", "stand_up")
"""Actions whose pelvis rests on the object (sitting down on it, standing up from it)."""
_CATEGORY_HANDS: dict[str, str] = {"umbrella": "right", "microphone": "right", "flag": "right"}
_PRONE = ("Head", "Chest", "Torso", "Pelvis", "L_Knee", "R_Knee")


class RuleLabeller:
    """Offline labeller: hands from the prompt or the action's default, a supporting part for
    sitting, and as ``separate`` the parts prone to accidental collisions for that action (the
    head under an overhead lift, the chest and torso in front of which objects are held, the knees
    and feet near floor-level objects, and the free hand)."""

    name = "rules"

    def labels(self, parsed: ParsedPrompt) -> ContactLabels:
        hands = parsed.hands or _CATEGORY_HANDS.get(parsed.category) or _DEFAULT_HANDS.get(parsed.action, "both")
        if parsed.action in SEATED_ACTIONS and parsed.hands is None:
            hands = "none"
        left = hands in ("left", "both")
        right = hands in ("right", "both")
        contact: list[str] = []
        if left:
            contact.append("L_Wrist")
        if right:
            contact.append("R_Wrist")
        separate: list[str] = []
        if parsed.action in SEATED_ACTIONS:
            contact.append("Pelvis")
            separate += ["Head", "Chest", "L_Toe", "R_Toe", "L_Ankle", "R_Ankle"]
            if not left:
                separate.append("L_Wrist")
            if not right:
                separate.append("R_Wrist")
        else:
            separate += list(_PRONE)
            if parsed.action in ("walk", "carry", "mop", "bounce"):
                separate += ["L_Ankle", "R_Ankle", "L_Toe", "R_Toe"]
            if left != right:
                free = "L" if right else "R"
                separate += [f"{free}_Wrist", f"{free}_Elbow"]
        separate = [p for p in dict.fromkeys(separate) if p not in contact]
        return ContactLabels(
            tuple(contact), tuple(separate), left, right, backend=self.name, details={"hands": hands, "action": parsed.action}
        )


# ------------------------------------------------------------------------------------ LLM labeller

_PARTS_TEXT = (
    "Pelvis, L_Knee, L_Ankle, L_Toe, R_Knee, R_Ankle, R_Toe, Torso, Chest, Neck, Head, "
    "L_Shoulder, L_Elbow, L_Wrist, R_Shoulder, R_Elbow, and R_Wrist"
)


def contact_prompt(motion: str, obj: str) -> str:
    """The paper's contact-label prompt (appendix, "Text Prompt for LLM"), verbatim."""
    return (
        f"In motion {motion}, involving an object {obj}, which body parts remain in constant contact "
        f"with {obj}, and which body parts never make contact (especially those prone to accidental "
        f"collisions)? Please classify only from the following body parts: {_PARTS_TEXT}. No additional "
        'description is required. Respond strictly in the following format: contact:["L_Wrist"], '
        'separate:["R_Elbow"].'
    )


def hand_prompt(motion: str, obj: str) -> str:
    """The paper's hand-contact prompt, verbatim."""
    return (
        f"In motion {motion}, involving an object {obj}, does the person\u2019s left hand or right hand "
        "remain in constant contact with the object? Provide a True or False judgment in the format: "
        "\u201cLeft Hand: True, Right Hand: False\u201d"
    )


_STRIP = " \t\r\n`\"'\u201c\u201d."
_CONTACT_RE = re.compile(r"^contact\s*:\s*\[(?P<c>[^\[\]]*)\]\s*[,;]?\s*separate\s*:\s*\[(?P<s>[^\[\]]*)\]$", re.IGNORECASE)
_ITEM_RE = re.compile(r'^\s*["\u201c\']?([A-Za-z_]+)["\u201d\']?\s*$')
_HAND_RE = re.compile(r"^left hand\s*:\s*(true|false)\s*[,;]?\s*right hand\s*:\s*(true|false)$", re.IGNORECASE)


def parse_contact_reply(reply: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``contact:[...], separate:[...]`` -> the two tuples; LabelError on anything else."""
    m = _CONTACT_RE.match(reply.strip(_STRIP))
    if not m:
        raise LabelError(f'malformed contact reply {reply!r}: expected contact:["..."], separate:["..."]')
    out = []
    for group in ("c", "s"):
        items = []
        body = m.group(group).strip()
        for raw in body.split(",") if body else []:
            im = _ITEM_RE.match(raw)
            if not im:
                raise LabelError(f"malformed item {raw.strip()!r} in contact reply {reply!r}")
            items.append(im.group(1))
        out.append(tuple(items))
    labels = ContactLabels(out[0], out[1], False, False)  # validates part names and overlap
    return labels.contact, labels.separate


def parse_hand_reply(reply: str) -> tuple[bool, bool]:
    """``Left Hand: True, Right Hand: False`` -> (True, False); LabelError on anything else."""
    m = _HAND_RE.match(reply.strip(_STRIP))
    if not m:
        raise LabelError(f"malformed hand reply {reply!r}: expected 'Left Hand: True, Right Hand: False'")
    return m.group(1).lower() == "true", m.group(2).lower() == "true"


def _chat_url(url: str) -> str:
    url = url.rstrip("/")
    if url.endswith("/chat/completions"):
        return url
    return url + "/chat/completions"


class LLMLabeller:
    """Contact labels from an OpenAI-compatible ``/chat/completions`` endpoint.

    Args:
        url: the API base (``http://host:port/v1``) or the full ``.../chat/completions`` URL.
        model: the model name sent in the request.
        api_key_env: environment variable holding the bearer key; when it is unset no
            ``Authorization`` header is sent (local servers such as vLLM or llama.cpp need none).
        max_attempts: requests per question before giving up (malformed replies, HTTP errors and
            timeouts all count as a failed attempt).
        timeout_s: per-request timeout.
        cache_dir: where valid replies are stored by request hash (None: no cache).
    """

    name = "llm"

    def __init__(
        self,
        url: str,
        model: str = "gpt-4o",
        api_key_env: str = "OPENAI_API_KEY",
        max_attempts: int = 3,
        timeout_s: float = 60.0,
        cache_dir: str | os.PathLike | None = None,
        temperature: float = 0.0,
    ):
        if not isinstance(url, str) or not re.match(r"^https?://[^/\s]+", url):
            raise LabelError(f"--llm-url must be an http(s) URL of an OpenAI-compatible API, got {url!r}")
        if max_attempts < 1:
            raise ValueError(f"max_attempts must be >= 1, got {max_attempts}")
        self.url = _chat_url(url)
        self.model = model
        self.api_key = os.environ.get(api_key_env) if api_key_env else None
        self.api_key_env = api_key_env
        self.max_attempts = int(max_attempts)
        self.timeout_s = float(timeout_s)
        self.temperature = float(temperature)
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None

    def _request_body(self, question: str) -> dict:
        return {"model": self.model, "temperature": self.temperature, "messages": [{"role": "user", "content": question}]}

    def _cache_path(self, body: dict) -> Path | None:
        if self.cache_dir is None:
            return None
        key = hashlib.sha256(json.dumps(body, sort_keys=True).encode("utf-8")).hexdigest()
        return self.cache_dir / f"{key}.json"

    def _post(self, body: dict) -> str:
        headers = {"Content-Type": "application/json"}
        if self.api_key:
            headers["Authorization"] = f"Bearer {self.api_key}"
        req = urllib.request.Request(self.url, data=json.dumps(body).encode("utf-8"), headers=headers, method="POST")
        with urllib.request.urlopen(req, timeout=self.timeout_s) as resp:
            payload = json.loads(resp.read().decode("utf-8"))
        try:
            return str(payload["choices"][0]["message"]["content"])
        except (KeyError, IndexError, TypeError):
            raise LabelError(f"the endpoint's response has no choices[0].message.content: {json.dumps(payload)[:300]}") from None

    def ask(self, question: str, parse):
        """Send ``question`` until ``parse(reply)`` succeeds (at most ``max_attempts`` times)."""
        body = self._request_body(question)
        cache = self._cache_path(body)
        if cache is not None and cache.is_file():
            return parse(json.loads(cache.read_text(encoding="utf-8"))["reply"]), True
        failures = []
        for _ in range(self.max_attempts):
            try:
                reply = self._post(body)
            except urllib.error.HTTPError as exc:
                hint = f" (set {self.api_key_env})" if exc.code in (401, 403) else ""
                failures.append(f"HTTP {exc.code} {exc.reason}{hint}")
                continue
            except (urllib.error.URLError, TimeoutError, ConnectionError) as exc:
                failures.append(f"no reply from {self.url}: {getattr(exc, 'reason', exc)}")
                continue
            except (LabelError, json.JSONDecodeError) as exc:
                failures.append(str(exc))
                continue
            try:
                value = parse(reply)
            except LabelError as exc:
                failures.append(str(exc))
                continue
            if cache is not None:
                atomic_write_text(cache, json.dumps({"question": question, "reply": reply}))
            return value, False
        raise LabelError(f"the LLM at {self.url} gave no valid answer in {self.max_attempts} attempts; last: {failures[-1]}")

    def labels(self, parsed: ParsedPrompt) -> ContactLabels:
        motion = parsed.text.rstrip(".")
        (contact, separate), _ = self.ask(contact_prompt(motion, parsed.object_phrase), parse_contact_reply)
        (left, right), _ = self.ask(hand_prompt(motion, parsed.object_phrase), parse_hand_reply)
        return ContactLabels(contact, separate, left, right, backend=self.name, details={"url": self.url, "model": self.model})


def make_labeller(backend: str = "rules", **kwargs):
    """The labeller named ``backend`` ("rules" or "llm"; the latter needs ``url=``)."""
    if backend == "rules":
        return RuleLabeller()
    if backend == "llm":
        if not kwargs.get("url"):
            raise LabelError("the llm contact labeller needs --llm-url (an OpenAI-compatible API base URL)")
        return LLMLabeller(**kwargs)
    raise LabelError(f"unknown contact-label backend {backend!r}; choose rules or llm")
