"""Prompt parsing: the object phrase, the action, the handedness and an optional duration.

A small lexicon, matched on word boundaries with the longest phrase first ("yoga ball" before
"ball", "wooden box" before "box"), so that the paper's prompts ("a man is walking forward with an
umbrella in his right hand") parse without a language model. The object phrase is what the paper
sends to its text-to-3D model; the action picks the motion primitive.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass

from reference_builder.templates import CATEGORIES


class PromptError(ValueError):
    """A prompt the builder cannot use (empty, or naming no known object)."""


OBJECT_PHRASES: dict[str, str] = {
    "acoustic guitar": "guitar",
    "electric guitar": "guitar",
    "guitar": "guitar",
    "barbell": "barbell",
    "dumbbell bar": "barbell",
    "weights": "barbell",
    "umbrella": "umbrella",
    "parasol": "umbrella",
    "microphone": "microphone",
    "mic": "microphone",
    "chair": "chair",
    "stool": "chair",
    "seat": "chair",
    "yoga ball": "yoga_ball",
    "exercise ball": "yoga_ball",
    "gym ball": "yoga_ball",
    "swiss ball": "yoga_ball",
    "fitness ball": "yoga_ball",
    "wooden box": "wooden_box",
    "wooden crate": "wooden_box",
    "crate": "wooden_box",
    "flag": "flag",
    "banner": "flag",
    "mop": "mop",
    "broom": "mop",
    "camera": "camera",
    "volleyball": "volleyball",
    "basketball": "volleyball",
    "football": "volleyball",
    "soccer ball": "volleyball",
    "ball": "volleyball",
    "box": "box",
    "cube": "box",
    "package": "box",
    "parcel": "box",
    "cylinder": "cylinder",
    "bottle": "cylinder",
    "bucket": "cylinder",
    "sphere": "sphere",
    "globe": "sphere",
}

ACTION_WORDS: dict[str, str] = {
    "sits down": "sit",
    "sitting down": "sit",
    "sit down": "sit",
    "sits": "sit",
    "sitting": "sit",
    "sit": "sit",
    "raising": "raise",
    "raises": "raise",
    "raise": "raise",
    "above his head": "raise",
    "above her head": "raise",
    "overhead": "raise",
    "over his head": "raise",
    "over her head": "raise",
    "lifting": "lift",
    "lifts": "lift",
    "lift": "lift",
    "picks up": "lift",
    "picking up": "lift",
    "playing": "play",
    "plays": "play",
    "play": "play",
    "strumming": "play",
    "strums": "play",
    "speaking": "speak",
    "speaks": "speak",
    "singing": "speak",
    "sings": "speak",
    "talking": "speak",
    "mopping": "mop",
    "mops": "mop",
    "cleaning": "mop",
    "sweeping": "mop",
    "waving": "wave",
    "waves": "wave",
    "wave": "wave",
    "taking a photo": "photo",
    "takes a photo": "photo",
    "taking a picture": "photo",
    "takes a picture": "photo",
    "photographing": "photo",
    "photo": "photo",
    "bouncing": "bounce",
    "bounces": "bounce",
    "dribbling": "bounce",
    "dribbles": "bounce",
    "carrying": "carry",
    "carries": "carry",
    "carry": "carry",
    "walking": "walk",
    "walks": "walk",
    "walk": "walk",
    "holding": "hold",
    "holds": "hold",
    "hold": "hold",
}
"""Phrase -> action; earlier, longer and more specific phrases win (see :func:`_find_action`)."""

ACTIONS: tuple[str, ...] = ("sit", "raise", "lift", "play", "speak", "mop", "wave", "photo", "bounce", "carry", "walk", "hold")
"""Actions in priority order: a prompt naming several ("walking ... holding") takes the first."""

_HANDS = (
    (r"\b(both|two) hands\b", "both"),
    (r"\b(his|her|their|the|one's)? ?right hand\b", "right"),
    (r"\b(his|her|their|the|one's)? ?left hand\b", "left"),
)
_DURATION = re.compile(r"\b(?:for\s+)?(\d+(?:\.\d+)?)\s*(seconds?|secs?|s)\b", re.IGNORECASE)


@dataclass(frozen=True)
class ParsedPrompt:
    text: str
    category: str
    object_phrase: str
    action: str
    hands: str | None
    """"left", "right", "both", or None when the prompt does not say."""
    duration_s: float | None

    def as_dict(self) -> dict:
        return asdict(self)


def _normalise(text: str) -> str:
    return re.sub(r"\s+", " ", text.strip().lower())


def _find_phrase(text: str, phrases) -> tuple[str, int] | None:
    """The longest phrase that occurs on word boundaries, with its position (earliest on ties)."""
    best = None
    for phrase in sorted(phrases, key=len, reverse=True):
        m = re.search(r"\b" + re.escape(phrase) + r"\b", text)
        if m and (best is None or len(phrase) > len(best[0]) or (len(phrase) == len(best[0]) and m.start() < best[1])):
            best = (phrase, m.start())
    return best


def _find_action(text: str) -> str:
    found = {ACTION_WORDS[p] for p in ACTION_WORDS if re.search(r"\b" + re.escape(p) + r"\b", text)}
    for action in ACTIONS:
        if action in found:
            return action
    return "hold"


def parse_prompt(text: str, object_category: str | None = None) -> ParsedPrompt:
    """Parse ``text``. ``object_category`` (from ``--object``/``--category``) overrides the lexicon."""
    if not isinstance(text, str) or not text.strip():
        raise PromptError("the prompt is empty; describe the interaction, e.g. 'a man is lifting a barbell with both hands'")
    norm = _normalise(text)
    found = _find_phrase(norm, OBJECT_PHRASES)
    if object_category is not None:
        if object_category not in CATEGORIES:
            raise PromptError(f"unknown object category {object_category!r}; known categories: {', '.join(CATEGORIES)}")
        category, phrase = object_category, (found[0] if found else object_category.replace("_", " "))
    elif found is None:
        raise PromptError(
            f"no known object in the prompt {text.strip()!r}; known categories: {', '.join(CATEGORIES)} "
            "(or give your own mesh with --object MESH --category NAME)"
        )
    else:
        phrase = found[0]
        category = OBJECT_PHRASES[phrase]
    hands = None
    for pattern, value in _HANDS:
        if re.search(pattern, norm):
            hands = value
            break
    duration = None
    m = _DURATION.search(norm)
    if m:
        duration = float(m.group(1))
        if duration <= 0:
            raise PromptError(f"the prompt's duration must be positive, got {m.group(0)!r}")
    return ParsedPrompt(
        text=text.strip(), category=category, object_phrase=phrase, action=_find_action(norm), hands=hands, duration_s=duration
    )
