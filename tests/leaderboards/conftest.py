import pytest


@pytest.fixture(scope="session")
def box_lift_task(tmp_path_factory):
    """A second small task beside the built-in BoxHold: the same hold, raising the box 15 cm in 1 s."""
    from zerohoi_env.objects import remesh
    from zerohoi_env.procedural import box_hold_reference
    from zerohoi_env.tasks import make_bundle

    motion, box = box_hold_reference(num_frames=30, lift_m=0.15)
    bundle = make_bundle(
        name="BoxLift",
        prompt="a person lifts a box with both hands",
        reference=motion,
        object_mesh=remesh(box, 0.03),
        object_category="box",
        contact=["L_Wrist", "R_Wrist"],
        separate=["Chest", "Pelvis"],
        hand_contact={"left": True, "right": True},
    )
    return bundle.save(tmp_path_factory.mktemp("tasks") / "BoxLift")
