"""Build checks that refuse a reference contradicting its own labels (issue 16).

:func:`hand_contact`: every hand the contact labels say holds the object must touch it in the
reference, by CP's rule (the hand point, joint 22/23, within 5 cm of an object vertex), in at
least :data:`MIN_CONTACT_SHARE` of the frames in which the motion holds it (all of them, or the
primitive's hold window: a throw lets go, a floor lift reaches first). A build that fails it is
refused with a message naming the hand and its share, unless ``allow`` (``--allow-no-contact``), which keeps the bundle,
prints a loud warning and records it in ``provenance.checks``.
"""

from __future__ import annotations

import sys
import warnings

import numpy as np

MIN_CONTACT_SHARE = 0.5
"""Least share of frames in which a labelled holding hand touches the object."""
CONTACT_THRESHOLD_M = 0.05


class ContactCheckError(ValueError):
    """A reference whose labelled holding hand does not touch the object."""


def hand_contact_shares(reference, mesh, threshold_m: float = CONTACT_THRESHOLD_M, frames: np.ndarray | None = None) -> np.ndarray:
    """(2,) share of ``frames`` (a (T,) mask; None: all) in which the left / right hand point is
    within ``threshold_m`` of the object."""
    from metrics.cp import hand_vertex_distance

    verts = reference.object_vertices(np.asarray(mesh.vertices))
    dist = hand_vertex_distance(reference.joints, verts)
    if frames is not None and np.any(frames):
        dist = dist[np.asarray(frames, dtype=bool)]
    return (dist < threshold_m).mean(axis=0)


def hand_contact(
    reference, mesh, labels, allow: bool = False, min_share: float = MIN_CONTACT_SHARE, frames: np.ndarray | None = None
) -> dict:
    """The check's record (``hand_contact_share``, and ``hand_contact_warning`` when allowed to fail).

    ``frames``: the frames in which the motion says the hands hold the object (a throw's hands
    before the release, a floor lift's after the reach); None: all of them."""
    shares = hand_contact_shares(reference, mesh, frames=frames)
    out: dict = {"hand_contact_share": {"left": round(float(shares[0]), 3), "right": round(float(shares[1]), 3)}}
    bad = [
        f"the {side} hand touches it in {100 * shares[i]:.0f}% of the frames it holds it in"
        for i, (side, on) in enumerate((("left", labels.left_hand), ("right", labels.right_hand)))
        if on and shares[i] < min_share
    ]
    if not bad:
        return out
    msg = (
        "the contact labels say the hands hold the object, but in the reference "
        + " and ".join(bad)
        + f" (at least {100 * min_share:.0f}% "
        "needed, hand point within 5 cm); the grasp does not fit this object (try another --category, or a mesh in metres)"
    )
    if not allow:
        raise ContactCheckError(msg + "; --allow-no-contact keeps such a bundle")
    warning = "WARNING: " + msg + " (kept: --allow-no-contact)"
    print(warning, file=sys.stderr)
    warnings.warn(warning, stacklevel=2)
    out["hand_contact_warning"] = msg
    return out
