"""The evaluation API: method strings, options, and the kinematic method."""

from __future__ import annotations

import pytest

from baselines.evaluate import METHODS, EvalOptions, MethodSpec, parse_method


def test_method_strings_parse_to_their_kinds():
    assert METHODS == ("kinematic", "pd-playback", "ppo", "zero-action", "random")
    for name in METHODS:
        assert parse_method(name) == MethodSpec(name)
    assert parse_method("ppo:runs/box/best.zip") == MethodSpec("ppo", "runs/box/best.zip")
    assert parse_method("chois:/data/chois_out") == MethodSpec("chois", "/data/chois_out")
    assert parse_method("hoidiff:results.npy") == MethodSpec("hoidiff", "results.npy")
    assert parse_method("my_pkg.policies:act") == MethodSpec("callable", "my_pkg.policies:act")


@pytest.mark.parametrize("bad", ["", "walk", "ppo:", "chois:", "not a module:fn", "mod:"])
def test_bad_method_strings_are_refused_with_the_list(bad):
    with pytest.raises(ValueError, match="method"):
        parse_method(bad)


def test_unknown_and_bad_options_name_the_option():
    with pytest.raises(ValueError, match="unknown.*'noise'"):
        EvalOptions.from_kwargs({"noise": 0.1})
    with pytest.raises(ValueError, match="init_noise"):
        EvalOptions.from_kwargs({"init_noise": -1.0})
    with pytest.raises(ValueError, match="action_mode"):
        EvalOptions.from_kwargs({"action_mode": "torque"})
    assert EvalOptions.from_kwargs({"init_noise": 0.05, "video": None}).init_noise == 0.05
