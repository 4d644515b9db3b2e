"""The walking centre of mass (reference_builder.gait) against the linear inverted pendulum's
closed form, a ZMP reference worked out by hand, and the whole body's dynamics of a planned walk."""

import numpy as np
import pytest

from reference_builder import gait, primitives
from reference_builder.templates import make_template
from zerohoi_env import body

FPS = 30.0


def test_com_follows_the_pendulum_solution_of_a_swaying_zmp():
    """A ZMP swaying as ``A sin(w t)`` is carried by the cart-table CoM ``A / (1 + z w^2 / g) sin(w t)``
    (substitute into ``p = c - (z / g) c''``); away from the clip's ends (held at rest) the planned
    path is that to within 2 mm, and its own cart-table ZMP is the reference to within 1 mm."""
    t = np.arange(240) / FPS
    w, amp, z = 2 * np.pi * 0.9, 0.09, 0.97
    zmp = (amp * np.sin(w * t))[:, None]
    com = gait.com_from_zmp(t, zmp, z)
    inner = slice(60, 180)
    np.testing.assert_allclose(com[inner, 0], amp / (1 + z * w**2 / gait.GRAVITY_M_S2) * np.sin(w * t[inner]), atol=0.002)
    np.testing.assert_allclose(gait.cart_table_zmp(t, com, z)[inner], zmp[inner], atol=0.001)
    # At rest at both ends: over the first and the last reference ZMP.
    np.testing.assert_allclose(com[[0, 1, 2, -3, -2, -1], 0], zmp[[0, 0, 0, -1, -1, -1], 0], atol=1e-6)


def test_zmp_reference_rests_on_the_stance_foot_and_moves_between_feet_in_double_support():
    t = np.arange(10) / 10.0
    feet = np.zeros((10, 2, 2))
    feet[:, 0] = [0.0, 0.1]  # left foot
    feet[:, 1] = [0.0, -0.1]
    feet[6:, 1] = [0.5, -0.1]  # the right foot lands at 0.5 before the left stance ends
    support = np.array([0, 0, 1, 1, 0, 0, -1, -1, 0, 0])
    zmp = gait.zmp_reference(t, feet, support)
    # By hand: midpoint of the feet at frame 0, the left foot on frames 2-3, the landed right
    # foot on 6-7, the final midpoint (0.25, 0) at frame 9, linear in time between.
    expected = np.array(
        [
            [0.0, 0.0],
            [0.0, 0.05],
            [0.0, 0.1],
            [0.0, 0.1],
            [1 / 6, 0.1 / 3],
            [1 / 3, -0.1 / 3],
            [0.5, -0.1],
            [0.5, -0.1],
            [0.375, -0.05],
            [0.25, 0.0],
        ]
    )
    np.testing.assert_allclose(zmp, expected, atol=1e-12)


def test_com_from_zmp_rejects_short_or_uneven_clips():
    with pytest.raises(ValueError, match="at least 6 frames"):
        gait.com_from_zmp(np.arange(5) / FPS, np.zeros((5, 2)), 1.0)
    with pytest.raises(ValueError, match="uniform step"):
        gait.com_from_zmp(np.r_[0.0, 0.1, 0.3, 0.4, 0.5, 0.6], np.zeros((6, 2)), 1.0)


def test_a_planned_walk_keeps_its_zero_moment_point_on_the_stance_foot():
    """The whole body's centre of mass (every primitive's mass, ``body.center_of_mass``) of the
    walking primitive, not the plan's own: on the frames where one foot swings clearly (its toe 2 cm
    over its standing height; a heel that lifts before toe-off still stands on its toe) and the
    other stands flat, the distance of the cart-table ZMP from the stance foot's sole (the line
    from the heel, 6 cm behind the ankle, to the tip, 5 cm past the toe joint, ``zerohoi_env.body``'s
    foot and toe boxes, 4.5 cm half-width) is at most 2.5 cm at the median and 10 cm on any frame
    (second differences of 30 fps positions are noisy). The walk whose pelvis followed the mean of
    the feet had a median of 0.35 m and up to 0.9 m."""
    mesh = make_template("umbrella", 0.05)
    m = primitives.generate(
        "walk_hold", "umbrella", mesh.metadata["frame_offset_m"], mesh.metadata["size_m"], False, True, duration_s=4.0
    ).motion
    com = body.center_of_mass(m.joints, m.global_rot)
    t = np.arange(m.num_frames) / m.fps
    zmp = gait.cart_table_zmp(t, com[:, :2], com[:, 2].mean())
    rest, toe_rest = primitives.ANKLE_HEIGHT_M, m.joints[0, 10, 2]
    off = []
    for k in range(m.num_frames):
        up = m.joints[k, [10, 11], 2] > toe_rest + 0.02
        down = m.joints[k, [7, 8], 2] < rest + 1e-6
        if up.sum() != 1 or down.sum() != 1:
            continue
        stance = int(np.flatnonzero(down)[0])
        ankle, toe = m.joints[k, 7 + stance, :2], m.joints[k, 10 + stance, :2]
        along = (toe - ankle) / np.linalg.norm(toe - ankle)
        heel, tip = ankle - 0.06 * along, toe + 0.05 * along
        u = np.clip(np.dot(zmp[k] - heel, tip - heel) / np.dot(tip - heel, tip - heel), 0.0, 1.0)
        off.append(np.linalg.norm(zmp[k] - (heel + u * (tip - heel))))
    assert len(off) > 40  # most of a 4 s walk is single support
    assert np.median(off) < 0.025 and max(off) < 0.10
