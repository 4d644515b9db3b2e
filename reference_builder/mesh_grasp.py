"""A grasp from the mesh itself, for an object with no template grasp (issue 16, "any object").

A user mesh of a category with no entry in ``grasp.GRASPS``, or whose category's template grasp
points lie off its surface (``--object suitcase.obj --category box``: the box grasp is for a 30 cm
cube), gets a grasp computed from its own shape:

- its principal axes and extents (PCA of the vertices) decide the hands when the prompt does not:
  an object longer than :data:`TWO_HAND_LENGTH_M` or wider than :data:`TWO_HAND_WIDTH_M` takes
  two hands, a smaller one one hand;
- thin parts are preferred as grasp sites: each sampled vertex's local thickness is the distance
  along its inward normal to the opposite surface (one ray each); a part between
  :data:`HANDLE_MIN_M` and :data:`HANDLE_MAX_M` thick is a handle (the highest one for one hand;
  two spread along the longest axis for two hands on a pole);
- without a thin part, two hands press the two end faces across the body (the longer horizontal
  axis goes across, as ``primitives`` orients it, :func:`across_axis`), found by rays from the
  centre, and one hand holds it palm-up from below.

The result is registered in ``grasp.GRASPS`` for the duration of one build (:func:`scope`), so
every stage that asks ``grasp.grasp_spec(category)`` sees it; :func:`apply` also records it in the
object's provenance and drops a hand the mesh grasp does not use from labels the prompt did not fix.
"""

from __future__ import annotations

import contextlib
from dataclasses import replace

import numpy as np

from reference_builder import grasp

TWO_HAND_LENGTH_M = 0.45
TWO_HAND_WIDTH_M = 0.28
HANDLE_MIN_M = 0.012
HANDLE_MAX_M = 0.05
OFF_SURFACE_M = 0.015
"""A template grasp point farther than this from the mesh surface does not fit the mesh."""
_SAMPLES = 1500


def across_axis(size_m) -> int:
    """The object axis (0 = x, 1 = y) held across the body: the longer horizontal one, unless it is
    longer than 0.9 m (then the shorter, so that the arms still reach its ends)."""
    size = np.asarray(size_m, dtype=float)
    longer = 0 if size[0] >= size[1] else 1
    return longer if size[longer] <= 0.9 else 1 - longer


def _ray_hit(mesh, origin: np.ndarray, direction: np.ndarray) -> np.ndarray | None:
    locs, _, _ = mesh.ray.intersects_location(origin[None], direction[None], multiple_hits=True)
    if len(locs) == 0:
        return None
    d = (locs - origin) @ direction
    return locs[np.argmax(d)]  # the outermost surface along the ray


def thickness(mesh, idx: np.ndarray) -> np.ndarray:
    """Local thickness (metres) at vertices ``idx``: the distance along the inward normal to the
    nearest surface beyond it (inf where the ray leaves the mesh: an open or inverted spot)."""
    v = np.asarray(mesh.vertices)[idx]
    n = -np.asarray(mesh.vertex_normals)[idx]
    origins = v + 1e-4 * n
    locs, ray_idx, _ = mesh.ray.intersects_location(origins, n, multiple_hits=False)
    out = np.full(len(idx), np.inf)
    if len(locs):
        out[ray_idx] = np.linalg.norm(locs - origins[ray_idx], axis=1)
    return out


def _thin_sites(mesh, rng) -> tuple[np.ndarray, np.ndarray]:
    nv = len(mesh.vertices)
    idx = np.sort(rng.choice(nv, size=min(nv, _SAMPLES), replace=False))
    t = thickness(mesh, idx)
    keep = (t >= HANDLE_MIN_M) & (t <= HANDLE_MAX_M)
    return idx[keep], t[keep]


def _handle_contact(mesh, vid: int, axis: np.ndarray, offset: np.ndarray) -> grasp.HandContact:
    """A handle grasp at vertex ``vid``: palm on it, normal inward, fingers across the handle."""
    p = np.asarray(mesh.vertices)[vid]
    normal = -np.asarray(mesh.vertex_normals)[vid]
    finger = np.cross(axis, normal)
    if np.linalg.norm(finger) < 1e-6:
        finger = np.cross([0.0, 0.0, 1.0], normal)
    finger = finger / max(np.linalg.norm(finger), 1e-9)
    if finger[0] < 0:
        finger = -finger
    return grasp.HandContact(tuple(p - offset), tuple(normal), tuple(finger), handle=True)


def grasp_from_mesh(mesh, seed: int = 0) -> tuple[grasp.GraspSpec, dict]:
    """The grasp of ``mesh`` (a finished template: centred, ``frame_offset_m`` in its metadata) and a
    record of how it was chosen."""
    rng = np.random.default_rng(seed)
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    offset = np.asarray(mesh.metadata.get("frame_offset_m", (0.0, 0.0, 0.0)), dtype=np.float64)
    centre = verts.mean(axis=0)
    evals, evecs = np.linalg.eigh(np.cov((verts - centre).T))
    axes = evecs[:, ::-1].T  # principal axes, longest first
    proj = (verts - centre) @ axes.T
    extents = proj.max(axis=0) - proj.min(axis=0)
    size = np.asarray(mesh.extents, dtype=np.float64)
    two_hands = bool(extents[0] > TWO_HAND_LENGTH_M or extents[1] > TWO_HAND_WIDTH_M)
    thin_idx, thin_t = _thin_sites(mesh, rng)
    info: dict = {
        "backend": "mesh",
        "principal_extents_m": [round(float(x), 4) for x in extents],
        "hands": "two" if two_hands else "one",
        "thin_vertices": int(len(thin_idx)),
    }
    bottom = (0.0, 0.0, float(verts[:, 2].min()) - offset[2])
    single = grasp.HandContact((float(centre[0] - offset[0]), float(centre[1] - offset[1]), bottom[2]), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0))
    if len(thin_idx):
        # One hand: the highest thin part (a carrying handle on top, the upper end of a pole).
        top = thin_idx[np.argmax(verts[thin_idx, 2])]
        near = thin_idx[np.linalg.norm(verts[thin_idx] - verts[top], axis=1) < 0.06]
        axis = axes[0]
        if len(near) >= 3:
            _, _, vt = np.linalg.svd(verts[near] - verts[near].mean(axis=0))
            axis = vt[0]
        single = _handle_contact(mesh, int(top), axis, offset)
        info["single"] = "handle"
    else:
        info["single"] = "palm under the object"
    a = across_axis(size)
    left = right = None
    elongated = extents[0] > 3.0 * extents[1]
    if two_hands and elongated and len(thin_idx):
        # A pole or a bar: two handle grasps spread along its length around the centre.
        s = (verts[thin_idx] - centre) @ axes[0]
        sites = []
        for target in (0.2, -0.2):
            want = np.clip(target, s.min(), s.max()) if s.ptp() > 0.1 else target
            sites.append(thin_idx[np.argmin(np.abs(s - want))])
        c0, c1 = (_handle_contact(mesh, int(v), axes[0], offset) for v in sites)
        # The hand on the +y (left) side takes the site farther along world +y (or +z for a pole).
        key = 1 if abs(axes[0][1]) > abs(axes[0][2]) else 2
        left, right = (c0, c1) if c0.point[key] >= c1.point[key] else (c1, c0)
        info["pair"] = "two handles along the longest axis"
    elif two_hands or not len(thin_idx):
        # Palms pressed on the two end faces across the body, a little below the centre.
        bb = 0.5 * (verts.min(axis=0) + verts.max(axis=0))
        origin = bb + np.array([0.0, 0.0, -0.15 * size[2]])
        contacts = []
        for sign in (1.0, -1.0):
            d = np.zeros(3)
            d[a] = sign
            hit = _ray_hit(mesh, origin, d)
            if hit is None:
                hit = origin + d * 0.5 * size[a]
            normal = tuple(-d)
            finger = (1.0, 0.0, 0.0) if a == 1 else (0.0, -1.0, 0.0)  # world forward (see primitives)
            contacts.append(grasp.HandContact(tuple(hit - offset), normal, finger, press_m=grasp.PALM_PRESS_M))
        left, right = contacts
        info["pair"] = f"end faces across the body (object axis {'xy'[a]})"
    top_z = float(verts[:, 2].max()) - offset[2]
    spec = grasp.GraspSpec(left, right, single, seat=(float(centre[0] - offset[0]), float(centre[1] - offset[1]), top_z), power=False)
    if not two_hands:
        spec = replace(spec, left=None, right=None) if len(thin_idx) else spec
    return spec, info


def template_fits(mesh, spec: grasp.GraspSpec) -> tuple[bool, float]:
    """Whether every grasp point of ``spec`` lies on ``mesh``'s surface (within :data:`OFF_SURFACE_M`);
    with the largest distance."""
    import trimesh

    offset = np.asarray(mesh.metadata.get("frame_offset_m", (0.0, 0.0, 0.0)), dtype=np.float64)
    pts = [np.asarray(c.point) + offset for c in (spec.left, spec.right, spec.single) if c is not None]
    if not pts:
        return True, 0.0
    _, dist, _ = trimesh.proximity.closest_point(mesh, np.array(pts))
    worst = float(np.max(dist))
    return worst <= OFF_SURFACE_M, worst


@contextlib.contextmanager
def scope():
    """Restore ``grasp.GRASPS`` after a build that registered a mesh grasp."""
    saved = dict(grasp.GRASPS)
    try:
        yield
    finally:
        grasp.GRASPS.clear()
        grasp.GRASPS.update(saved)


def apply(mesh, parsed, labels, object_prov: dict, user_mesh: bool):
    """Register a mesh grasp for a user mesh that needs one; returns (labels, object_prov).

    A hand the mesh grasp does not use (a small object takes one hand) is dropped from labels the
    prompt did not fix, recorded in the provenance; a prompt that names both hands keeps both."""
    if not user_mesh:
        return labels, object_prov
    category = parsed.category
    known = category in grasp.GRASPS
    if known:
        fits, worst = template_fits(mesh, grasp.GRASPS[category])
        if fits:
            return labels, {**object_prov, "grasp": {"backend": "template", "category": category, "off_surface_m": round(worst, 4)}}
    spec, info = grasp_from_mesh(mesh)
    if known:
        info["why"] = f"the {category} template grasp lies {worst:.3f} m off this mesh's surface"
    else:
        info["why"] = f"no template grasp for category {category!r}"
    grasp.GRASPS[category] = spec
    if labels.left_hand and labels.right_hand and spec.left is None and parsed.hands is None:
        from dataclasses import replace as dc_replace

        contact = tuple(p for p in labels.contact if p != "L_Wrist")
        separate = tuple(dict.fromkeys(list(labels.separate) + ["L_Wrist", "L_Elbow"]))
        separate = tuple(p for p in separate if p not in contact)
        labels = dc_replace(labels, contact=contact, separate=separate, left_hand=False, details={**labels.details, "hands": "right"})
        info["labels"] = "one-handed object: the left hand was dropped from the contact labels"
    return labels, {**object_prov, "grasp": info}
