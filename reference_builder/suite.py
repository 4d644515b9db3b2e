"""The built-in task suite: the source paper's prompts, built into ``zerohoi_env/data/tasks/``.

The five prompts of the paper's image-pipeline figure, its video example ("a man is raising a
wooden box above his head") and the objects of its analysis section (flag, mop, camera,
volleyball, yoga ball). The bundles ship prebuilt; ``zerohoi suite`` rebuilds them, and the
procedural smoke task ``BoxHold`` (:mod:`zerohoi_env.procedural`) with them.

Suite settings differ from a default ``zerohoi build`` in one documented way: objects are
remeshed to 2 cm edges instead of 1 cm, which keeps the whole suite under 20 MB (CP's 5 cm
vertex rule stays meaningful at 2 cm). Object poses come from the 6-DoF fit; milestones where it
fails, where its silhouette disagrees with the image (IoU under 0.85) or where it strays from the
prior's intended pose take the prior's pose, as each bundle's ``provenance.pose6d.replaced_by_prior``
says: every milestone of the thin flag and mop poles, four of the umbrella's, no other.
"""

from __future__ import annotations

from pathlib import Path

from zerohoi_env.task_index import builtin_tasks_dir

SUITE: dict[str, str] = {
    "GuitarPlay": "a man is playing the guitar",
    "BarbellLift": "a man is lifting a barbell with both hands",
    "UmbrellaWalk": "a man is walking forward with an umbrella in his right hand",
    "MicrophoneSpeak": "a man is holding a microphone in his right hand and speaking",
    "ChairSit": "a man gradually sits down on a chair",
    "WoodenBoxRaise": "a man is raising a wooden box above his head",
    "FlagWave": "a man is waving a flag in his right hand",
    "MopFloor": "a man is mopping the floor with a mop",
    "CameraPhoto": "a man is taking a photo with a camera",
    "VolleyballHold": "a man is holding a volleyball in his right hand",
    "YogaBallHold": "a man is holding a yoga ball with both hands",
}
SUITE_MAX_EDGE_M = 0.02
PROCEDURAL_TASK = "BoxHold"
"""The smoke task built by :mod:`zerohoi_env.procedural`, not by the prompt pipeline."""
SUITE_MILESTONES = 8


def build_suite(
    out_dir: str | Path | None = None, names: list[str] | None = None, pose6d: str = "fit", seed: int = 0, progress: bool = True
) -> dict:
    """Build the named suite tasks (all by default); returns {name: BuildResult}."""
    from reference_builder.pipeline import BuildConfig, build

    out_dir = Path(out_dir) if out_dir is not None else builtin_tasks_dir()
    unknown = sorted(set(names or []) - set(SUITE))
    if unknown:
        raise ValueError(f"unknown suite tasks {unknown}; the suite is {', '.join(SUITE)}")
    results = {}
    for name in names or list(SUITE):
        cfg = BuildConfig(
            out=str(out_dir / name),
            name=name,
            milestones=SUITE_MILESTONES,
            seed=seed,
            max_edge_m=SUITE_MAX_EDGE_M,
            pose6d=pose6d,
            progress=progress,
        )
        results[name] = build(SUITE[name], cfg)
    return results


def add_grasps(bundle, squeeze_depth_m: float | None = None, key_frames=(), clear_hands: bool = True):
    """``bundle`` with its holding hands' fingers closed onto the object and, with ``clear_hands``,
    its palms moved clear of it first (the build's ``palms`` and ``fingers`` stages alone: the arms'
    rotations and ``hand_rot`` in the reference, ``grip`` (with ``clear_hands``, the arms as they
    were and the fingers touching from them in ``drive``: the body's PD targets), ``provenance["palms"]`` and
    ``["fingers"]``; see ``BuildConfig.clear_hands``); the rest of the body and the object motion
    are untouched.

    ``key_frames``: where to close (see :func:`~reference_builder.finger_grasp.grasp_reference`);
    the default, none, closes each hand once at its middle holding frame: the built-in holds keep
    the object still in the hand, and a closure costs 10-30 s on one core."""
    import dataclasses

    from reference_builder.grasp import power_sides
    from reference_builder.hold import hold_hands
    from reference_builder.pipeline import BuildConfig

    depth = BuildConfig.squeeze_depth_m if squeeze_depth_m is None else squeeze_depth_m
    sides = tuple(s for s, key in enumerate(("left", "right")) if bundle.hand_contact[key])
    # The arms as placed: a bundle cleared before keeps them as its body targets.
    placed = bundle.reference.replace(local_rot=bundle.drive_or_reference.local_rot)
    held = hold_hands(
        placed,
        bundle.object_mesh,
        sides,
        clear=clear_hands,
        key_frames=key_frames,
        squeeze_depth_m=depth,
        wrap_sides=power_sides(bundle.object_category, sides),
    )
    return dataclasses.replace(
        bundle,
        reference=held.reference,
        grip=held.grip,
        drive=held.drive,
        provenance={**bundle.provenance, "palms": held.palms, "fingers": held.fingers},
    )
