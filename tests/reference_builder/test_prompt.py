"""Prompt parsing on the paper's prompts and on bad input."""

import pytest

from reference_builder.prompt import PromptError, parse_prompt


@pytest.mark.parametrize(
    "text, category, action, hands",
    [
        ("A man is playing the guitar.", "guitar", "play", None),
        ("A man is lifting a barbell with both hands.", "barbell", "lift", "both"),
        ("A man is walking forward with an umbrella in his right hand.", "umbrella", "walk", "right"),
        ("A man is holding a microphone in his right hand and speaking.", "microphone", "speak", "right"),
        ("A man gradually sits down on a chair.", "chair", "sit", None),
        ("a man is raising a wooden box above his head", "wooden_box", "raise", None),
        ("a man is holding a yoga ball", "yoga_ball", "hold", None),
        ("a woman carries a box in her left hand", "box", "carry", "left"),
        ("a man stands up from a chair", "chair", "stand_up", None),
        ("a woman is getting up from a yoga ball", "yoga_ball", "stand_up", None),
    ],
)
def test_paper_prompts(text, category, action, hands):
    p = parse_prompt(text)
    assert (p.category, p.action, p.hands) == (category, action, hands)


def test_longest_phrase_wins_and_duration_is_read():
    p = parse_prompt("a person bounces a yoga ball for 2.5 seconds")
    assert p.category == "yoga_ball" and p.object_phrase == "yoga ball"
    assert p.duration_s == pytest.approx(2.5)
    assert parse_prompt("a man holds a ball").duration_s is None


def test_empty_prompt_is_refused():
    with pytest.raises(PromptError, match="empty"):
        parse_prompt("   ")


def test_unknown_object_lists_categories_and_the_object_option():
    with pytest.raises(PromptError) as err:
        parse_prompt("a man is riding a unicycle")
    msg = str(err.value)
    assert "guitar" in msg and "--object" in msg and "\n" not in msg


def test_category_override_for_a_user_mesh():
    p = parse_prompt("a man is holding a unicycle", object_category="cylinder")
    assert p.category == "cylinder"
    with pytest.raises(PromptError, match="ride, which has no motion primitive"):
        parse_prompt("a man is riding a unicycle", object_category="cylinder")
    with pytest.raises(PromptError, match="unknown object category"):
        parse_prompt("a man", object_category="unicycle")
