"""Prompt parsing: the object phrase, the action, the handedness, spatial modifiers and a duration.

A small lexicon, matched on word boundaries with the longest phrase first ("yoga ball" before
"ball", "wooden box" before "box"), so that the paper's prompts ("a man is walking forward with an
umbrella in his right hand") parse without a language model. The object phrase is what the paper
sends to its text-to-3D model; the action picks the motion primitive.

No silent fallbacks (issue 16): the action comes from :mod:`reference_builder.vocabulary` (the
lexicon, then a sentence-embedding matcher when installed) and a prompt with no supported action is
refused, never read as "hold"; the match is recorded in ``action_match``. An object phrase with no
procedural template is refused unless the user gives its mesh (``object_mesh``), and then any
category name goes (``--category suitcase``, or the prompt's object phrase, or the file name).
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass

from reference_builder.templates import CATEGORIES


class PromptError(ValueError):
    """A prompt the builder cannot use (empty, naming no known object, or no supported action)."""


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
    "stands up": "stand_up",
    "standing up": "stand_up",
    "stand up": "stand_up",
    "gets up": "stand_up",
    "getting up": "stand_up",
    "get up": "stand_up",
    "rises from": "stand_up",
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
    "pushing": "push",
    "pushes": "push",
    "push": "push",
    "shoving": "push",
    "shoves": "push",
    "throwing": "throw",
    "throws": "throw",
    "throw": "throw",
    "tossing": "throw",
    "tosses": "throw",
    "toss": "throw",
    "hurls": "throw",
    "hurling": "throw",
    "kicking": "kick",
    "kicks": "kick",
    "kick": "kick",
    "puts down": "put_down",
    "putting down": "put_down",
    "put down": "put_down",
    "sets down": "put_down",
    "setting down": "put_down",
    "lowers": "put_down",
    "puts": "put_down",
    "putting": "put_down",
    "sets": "put_down",
    "places": "put_down",
    "placing": "put_down",
    "pulling": "pull",
    "pulls": "pull",
    "pull": "pull",
    "dragging": "pull",
    "drags": "pull",
    "drag": "pull",
    "drinking": "drink",
    "drinks": "drink",
    "drink": "drink",
    "sips": "drink",
}
"""Phrase -> action; earlier, longer and more specific phrases win (see :func:`_find_action`)."""

ACTIONS: tuple[str, ...] = (
    "sit",
    "stand_up",
    "kick",
    "throw",
    "drink",
    "put_down",
    "pull",
    "raise",
    "lift",
    "push",
    "play",
    "speak",
    "mop",
    "wave",
    "photo",
    "bounce",
    "carry",
    "walk",
    "hold",
)
"""Actions in priority order: a prompt naming several ("walking ... holding") takes the first."""

_HANDS = (
    (r"\b(both|two) hands\b", "both"),
    (r"\b(his|her|their|the|one's)? ?right hand\b", "right"),
    (r"\b(his|her|their|the|one's)? ?left hand\b", "left"),
)
MODIFIERS: dict[str, str] = {
    "from the floor": "from_floor",
    "off the floor": "from_floor",
    "from the ground": "from_floor",
    "off the ground": "from_floor",
    "up from the floor": "from_floor",
    "above his head": "overhead",
    "above her head": "overhead",
    "above their head": "overhead",
    "above the head": "overhead",
    "over his head": "overhead",
    "over her head": "overhead",
    "overhead": "overhead",
    "onto the table": "onto_table",
    "onto a table": "onto_table",
    "on the table": "onto_table",
    "on a table": "onto_table",
    "onto the desk": "onto_table",
    "on the desk": "onto_table",
}
"""Spatial phrases: ``from_floor`` (the object starts on the floor; the person bends to reach it),
``overhead`` (the object goes above the head: the raise primitive) and ``onto_table`` (a put down
ends on a table in front, which the task's scene then holds)."""
ACTION_HANDS: dict[str, str] = {"kick": "none", "drink": "right"}
"""The hands of an action when the prompt names none (the rule labeller's defaults hold for the
others): a kick is done with the feet, a drink with one hand."""
PERSON_WORDS = ("man", "woman", "person", "boy", "girl", "child", "kid", "guy", "lady", "someone", "human", "people", "athlete")
_NOUN_STOP = r"(?:from|with|in|on|onto|above|over|under|across|along|to|towards|toward|into|while|and|for|at|by|off|up|down|around)"
_DURATION = re.compile(r"\b(?:for\s+)?(\d+(?:\.\d+)?)\s*(seconds?|secs?|s)\b", re.IGNORECASE)


@dataclass(frozen=True)
class ParsedPrompt:
    text: str
    category: str
    object_phrase: str
    action: str
    hands: str | None
    """"left", "right", "both", "none" (an action done with the feet), or None when the prompt does
    not say (and :data:`ACTION_HANDS` has no default for the action)."""
    duration_s: float | None
    modifiers: tuple[str, ...] = ()
    """Spatial modifiers found in the prompt (:data:`MODIFIERS`)."""
    action_match: dict | None = None
    """How the action was chosen (``vocabulary.ActionMatch.as_dict``): method, phrase, similarity."""
    template: bool = True
    """Whether the category has a procedural template (False: the user's mesh only)."""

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


def _find_action(text: str) -> str | None:
    """The lexicon's action for ``text`` (None when no phrase is known; see vocabulary.py)."""
    found = {ACTION_WORDS[p] for p in ACTION_WORDS if re.search(r"\b" + re.escape(p) + r"\b", text)}
    for action in ACTIONS:
        if action in found:
            return action
    return None


def category_name(text: str) -> str:
    """A category key from a free name ("Shopping cart" -> "shopping_cart")."""
    return re.sub(r"[^a-z0-9]+", "_", text.strip().lower()).strip("_")


def object_noun_phrase(norm: str) -> str | None:
    """The first noun phrase after an article that is not the person ("a man is pushing a shopping
    cart" -> "shopping cart"), cut at a preposition; None when there is none."""
    tokens = re.findall(r"[a-z][a-z\-]*", norm)
    for i, tok in enumerate(tokens):
        if tok not in ("a", "an", "the", "his", "her", "their", "some"):
            continue
        words = []
        for w in tokens[i + 1 : i + 4]:
            if re.fullmatch(_NOUN_STOP, w) or w in ("is", "are", "was", "who", "that", "a", "an", "the"):
                break
            words.append(w)
        if words and not set(words) & set(PERSON_WORDS) and words[0] not in ("right", "left", "both", "two", "floor", "ground", "head"):
            return " ".join(words)
    return None


def _action_query(norm: str, phrase: str | None) -> str:
    """The action phrase for the embedding matcher: the prompt with the object as "it" and the hand,
    duration and spatial phrases removed."""
    q = norm
    if phrase:
        q = re.sub(r"\b(?:a|an|the|his|her|their)?\s*" + re.escape(phrase) + r"\b", "it", q)
    for pattern, _ in _HANDS:
        q = re.sub(r"\b(?:with|in|using)\s+" + pattern, "", q)
    q = _DURATION.sub("", q)
    for mod in sorted(MODIFIERS, key=len, reverse=True):
        q = q.replace(mod, "")
    return re.sub(r"\s+", " ", q).strip(" .,")


def parse_prompt(text: str, object_category: str | None = None, object_mesh: str | None = None, matcher=None) -> ParsedPrompt:
    """Parse ``text``. ``object_category`` (``--category``) overrides the lexicon; with
    ``object_mesh`` (``--object``) any category name goes. ``matcher``: a
    ``vocabulary`` matcher (default :func:`vocabulary.default_matcher`)."""
    from reference_builder import vocabulary

    if not isinstance(text, str) or not text.strip():
        raise PromptError("the prompt is empty; describe the interaction, e.g. 'a man is lifting a barbell with both hands'")
    norm = _normalise(text)
    found = _find_phrase(norm, OBJECT_PHRASES)
    known = ", ".join(CATEGORIES)
    if object_category is not None:
        category = category_name(object_category)
        if category in CATEGORIES:
            phrase = found[0] if found else category.replace("_", " ")
        elif object_mesh is None or not category:
            raise PromptError(
                f"unknown object category {object_category!r}: it has no procedural template (known categories: {known}); "
                "give its mesh with --object MESH --category NAME"
            )
        else:
            phrase = category.replace("_", " ") if re.search(r"\b" + re.escape(category.replace("_", " ")) + r"\b", norm) else None
            phrase = phrase or (found[0] if found else None) or object_noun_phrase(norm) or category.replace("_", " ")
    elif found is not None:
        phrase = found[0]
        category = OBJECT_PHRASES[phrase]
    elif object_mesh is not None:
        from pathlib import Path

        stem = category_name(Path(object_mesh).stem)
        noun = object_noun_phrase(norm)
        phrase = stem.replace("_", " ") if stem and re.search(r"\b" + re.escape(stem.replace("_", " ")) + r"\b", norm) else None
        if noun and phrase and phrase in noun:
            phrase = noun  # "shopping cart" for cart.obj
        phrase = phrase or noun or stem.replace("_", " ")
        category = category_name(phrase)
        if not category:
            raise PromptError(f"cannot name the object of {text.strip()!r}; give --category NAME with --object")
    else:
        noun = object_noun_phrase(norm)
        what = f"no procedural template for {noun!r}" if noun else "no known object"
        raise PromptError(
            f"{what} in the prompt {text.strip()!r}; known categories: {known} (or give your own mesh with --object MESH --category NAME)"
        )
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
    modifiers = tuple(dict.fromkeys(v for k, v in sorted(MODIFIERS.items(), key=lambda kv: -len(kv[0])) if k in norm))
    matcher = matcher if matcher is not None else vocabulary.default_matcher()
    match = matcher.match(norm, _action_query(norm, phrase))
    if hands is None:
        hands = ACTION_HANDS.get(match.action)
    return ParsedPrompt(
        text=text.strip(),
        category=category,
        object_phrase=phrase,
        action=match.action,
        hands=hands,
        duration_s=duration,
        modifiers=modifiers,
        action_match=match.as_dict(),
        template=category in CATEGORIES,
    )
