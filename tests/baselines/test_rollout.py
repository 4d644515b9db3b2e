"""Physics methods: pd-playback, zero-action, random, module:function, and the outcome."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.evaluate import evaluate
from baselines.rollout import label_agreement
from zerohoi_env.rewards import RewardWeights
from zerohoi_env.skeleton import BODY_INDEX

THRESHOLD_N = RewardWeights().contact_threshold_n


def test_label_agreement_counts_labelled_part_frames_by_hand():
    forces = np.zeros((4, 24, 3))
    forces[:2, BODY_INDEX["L_Hand"], 2] = 5.0  # L_Wrist part touches in frames 0, 1 (through its Hand body)
    forces[3, BODY_INDEX["Chest"], 0] = 5.0  # a separate part touches in frame 3
    forces[:, BODY_INDEX["R_Wrist"], 1] = 0.5 * THRESHOLD_N  # below the threshold: no contact
    # L_Wrist (contact): 2 of 4 agree; R_Wrist (contact): 0 of 4; Chest (separate): 3 of 4.
    assert label_agreement(forces, ["L_Wrist", "R_Wrist"], ["Chest"]) == pytest.approx(5 / 12)
    assert label_agreement(forces, [], []) is None
    assert label_agreement(None, ["L_Wrist"], []) is None


def test_label_agreement_uses_the_contact_rewards_rule_summed_part_force_at_the_threshold():
    forces = np.zeros((3, 24, 3))
    # Frame 0: two bodies of the part each at 0.6 x threshold, summed 1.2 x: touching.
    forces[0, BODY_INDEX["L_Wrist"], 2] = forces[0, BODY_INDEX["L_Hand"], 2] = 0.6 * THRESHOLD_N
    # Frame 1: exactly the threshold: touching (the reward's ">=" rule).
    forces[1, BODY_INDEX["L_Hand"], 0] = THRESHOLD_N
    # Frame 2: opposite forces on the two bodies cancel: not touching.
    forces[2, BODY_INDEX["L_Wrist"], 1], forces[2, BODY_INDEX["L_Hand"], 1] = 2 * THRESHOLD_N, -2 * THRESHOLD_N
    assert label_agreement(forces, ["L_Wrist"], []) == pytest.approx(2 / 3)


@pytest.fixture(scope="module")
def pd():
    return evaluate("BoxHold", "pd-playback", seed=0)


def test_pd_playback_rollout_and_outcome_are_consistent(pd):
    out = pd.outcome
    assert set(out) >= {"success", "episode_len", "label_agreement"}
    assert pd.motion.num_frames == out["episode_len"] + 1 and pd.motion.contact_forces is not None
    assert 1 <= out["episode_len"] <= out["reference_len"]
    assert out["success"] == (
        not out["terminated_early"] and out["episode_len"] == out["reference_len"] and out["final_object_pos_err_m"] < 0.10
    )
    assert 0.0 <= out["label_agreement"] <= 1.0
    # The simulated start is the reference's first frame (no init noise).
    from zerohoi_env.tasks import load_task

    np.testing.assert_allclose(pd.motion.joints[0], load_task("BoxHold").reference.joints[0], atol=1e-5)


def test_a_module_function_returning_zeros_is_pd_playback(pd):
    res = evaluate("BoxHold", "tests.baselines.policies_for_tests:zeros", seed=0)
    np.testing.assert_array_equal(res.motion.joints, pd.motion.joints)
    assert res.outcome == pd.outcome


def test_random_is_seeded_and_zero_action_ignores_the_reference(pd):
    a, b = (evaluate("BoxHold", "random", seed=5) for _ in range(2))
    np.testing.assert_array_equal(a.motion.joints, b.motion.joints)
    c = evaluate("BoxHold", "random", seed=6)
    n = min(a.motion.num_frames, c.motion.num_frames)
    assert not np.array_equal(a.motion.joints[:n], c.motion.joints[:n])
    zero = evaluate("BoxHold", "zero-action", seed=0)
    assert zero.motion.meta["action_mode"] == "absolute"
    n = min(zero.motion.num_frames, pd.motion.num_frames)
    assert not np.allclose(zero.motion.joints[1:n], pd.motion.joints[1:n], atol=1e-3)


def test_init_noise_makes_seeds_differ():
    a = evaluate("BoxHold", "pd-playback", seed=1, init_noise=0.05)
    b = evaluate("BoxHold", "pd-playback", seed=2, init_noise=0.05)
    assert not np.allclose(a.motion.joints[0], b.motion.joints[0])


def test_unknown_callable_and_missing_shipped_policy_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="cannot import module"):
        evaluate("BoxHold", "no_such_module_xyz:act")
    with pytest.raises(ValueError, match="no callable"):
        evaluate("BoxHold", "tests.baselines.policies_for_tests:missing")
    with pytest.raises(FileNotFoundError, match="checkpoint"):
        evaluate("BoxHold", f"ppo:{tmp_path / 'none.zip'}")
