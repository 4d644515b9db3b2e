"""The fit without a depth map: the touching hand, the template's size and the image's grey levels
are its only cues, on a synthetic contact case whose ground truth the estimator never sees."""

import dataclasses

import numpy as np
import pytest

from reference_builder import templates
from reference_builder.pose6d import Pose6DConfig, fit_object_poses
from reference_builder.pose6d.synthetic import evaluate, make_case

FAST = Pose6DConfig(stage_iters=(15, 15, 10), search_view_set="cube24", refine_candidates=1, local_starts=2)


@pytest.fixture(scope="module")
def contact_case():
    tpl = templates.make_template("camera")
    case = make_case(tpl, "camera", "exact", np.random.default_rng(0), contact=True)
    case.observation = dataclasses.replace(case.observation, depth=None)
    return tpl, case


def test_an_exact_template_touching_a_hand_is_placed_without_depth(contact_case):
    tpl, case = contact_case
    fit = fit_object_poses([case.observation], tpl, case.joints[None], case.global_rot[None], hand_contact=case.hand_contact, config=FAST)[
        0
    ]
    err = evaluate(case, tpl, fit, use_coarse=False)
    assert err["rot_deg"] < 10.0 and err["trans_cm"] < 5.0, (err, fit.method)
    # the template's own texture: the render and the image agree pixel for pixel
    assert fit.scores["photometric"] > 0.8
