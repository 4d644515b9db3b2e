"""The whole fit on synthetic cases whose ground truth the estimator never sees."""

import numpy as np
import pytest

from reference_builder import templates
from reference_builder.pose6d import ObjectObservation, Pose6DConfig, fit_object_poses
from reference_builder.pose6d.synthetic import evaluate, make_case

FAST = Pose6DConfig(stage_iters=(15, 15, 10), search_view_set="cube24", refine_candidates=1)


@pytest.fixture(scope="module")
def camera_template():
    return templates.make_template("camera")


def test_exact_template_view_is_recovered(camera_template):
    case = make_case(camera_template, "camera", "exact", np.random.default_rng(3))
    fit = fit_object_poses(
        [case.observation], camera_template, case.joints[None], case.global_rot[None], hand_contact=(False, False), config=FAST
    )[0]
    err = evaluate(case, camera_template, fit, use_coarse=False)
    assert err["rot_deg"] < 2.0 and err["trans_cm"] < 1.0, (err, fit.method, fit.flags)
    assert fit.ok and fit.silhouette_iou > 0.9
    assert np.isclose(np.linalg.norm(fit.object_rot), 1.0)


def test_no_object_pixels_and_no_features_are_flagged_not_raised(camera_template):
    case = make_case(camera_template, "camera", "exact", np.random.default_rng(4))
    o = case.observation
    empty = ObjectObservation(o.rgb, o.human_mask, np.zeros_like(o.object_mask), o.depth, o.camera)
    grey = np.full_like(o.rgb, 128)  # a featureless image: no SIFT keypoint anywhere
    flat = ObjectObservation(grey, o.human_mask, o.object_mask, o.depth, o.camera)
    cfg = FAST.replace(stage_iters=(5, 0, 0), use_search=True)
    fits = fit_object_poses(
        [empty, flat],
        camera_template,
        np.stack([case.joints] * 2),
        np.stack([case.global_rot] * 2),
        hand_contact=(False, False),
        config=cfg,
    )
    assert not fits[0].ok and "no_object_pixels" in fits[0].flags and fits[0].method == "none"
    assert "no_features" in fits[1].flags
    assert np.all(np.isfinite(fits[1].object_pos))


def test_bad_inputs_name_the_argument(camera_template):
    case = make_case(camera_template, "camera", "exact", np.random.default_rng(5))
    with pytest.raises(ValueError, match="joints"):
        fit_object_poses([case.observation], camera_template, case.joints, case.global_rot[None])
    o = case.observation
    bad = ObjectObservation(o.rgb[:10], o.human_mask, o.object_mask, o.depth, o.camera)
    with pytest.raises(ValueError, match="rgb"):
        fit_object_poses([bad], camera_template, case.joints[None], case.global_rot[None])
    with pytest.raises(ValueError, match="preset"):
        Pose6DConfig(preset="fast")


def test_a_sequence_starts_each_frame_from_the_previous_fit(camera_template):
    case = make_case(camera_template, "camera", "exact", np.random.default_rng(3))
    o = case.observation
    # frame 2 shows the same pose with no texture left: only the previous fit can explain it
    blank = ObjectObservation(np.full_like(o.rgb, 128), o.human_mask, o.object_mask, o.depth, o.camera)
    cfg = FAST.replace(use_search=False, use_icp=False, stage_iters=(10, 0, 0))
    joints, grot = np.stack([case.joints] * 2), np.stack([case.global_rot] * 2)
    seq = fit_object_poses([o, blank], camera_template, joints, grot, hand_contact=(False, False), config=cfg)
    alone = fit_object_poses([blank], camera_template, joints[:1], grot[:1], hand_contact=(False, False), config=cfg)[0]
    first, second = (evaluate(case, camera_template, f, use_coarse=False) for f in seq)
    assert first["rot_deg"] < 2.0
    assert second["rot_deg"] < 3.0 and second["trans_cm"] < 1.5, (second, seq[1].method)
    assert "previous" in seq[1].method
    assert evaluate(case, camera_template, alone, use_coarse=False)["rot_deg"] > 10.0


def test_a_frame_the_previous_fit_explains_is_tracked_and_any_other_is_searched(camera_template):
    a = make_case(camera_template, "camera", "exact", np.random.default_rng(3))
    b = make_case(camera_template, "camera", "exact", np.random.default_rng(6))
    cases = [a, a, b]
    fits = fit_object_poses(
        [c.observation for c in cases],
        camera_template,
        np.stack([c.joints for c in cases]),
        np.stack([c.global_rot for c in cases]),
        hand_contact=(False, False),
        config=FAST,
    )
    assert [f.scores["tracked"] for f in fits] == [False, True, False]
    assert "features" not in fits[1].method and "search" not in fits[1].method
    for c, f in zip(cases, fits):
        err = evaluate(c, camera_template, f, use_coarse=False)
        assert err["rot_deg"] < 2.0 and err["trans_cm"] < 1.0, (err, f.method)
    untracked = fit_object_poses(
        [a.observation] * 2,
        camera_template,
        np.stack([a.joints] * 2),
        np.stack([a.global_rot] * 2),
        (False, False),
        FAST.replace(track_iou=0.0),
    )
    assert not untracked[1].scores["tracked"]
