"""The built-in suite ships as buildable, loadable, small bundles of the paper's prompts."""

import numpy as np
import pytest

from reference_builder.suite import SUITE
from zerohoi_env.tasks import TaskBundle, builtin_tasks_dir


def test_suite_has_the_papers_prompts():
    prompts = set(SUITE.values())
    for text in (
        "a man is playing the guitar",
        "a man is lifting a barbell with both hands",
        "a man is walking forward with an umbrella in his right hand",
        "a man is holding a microphone in his right hand and speaking",
        "a man gradually sits down on a chair",
        "a man is raising a wooden box above his head",
    ):
        assert text in prompts
    objects = " ".join(prompts)
    for obj in ("flag", "mop", "camera", "volleyball", "yoga ball"):
        assert obj in objects
    assert "BoxHold" not in SUITE  # the foundation's smoke task


@pytest.mark.parametrize("name", sorted(SUITE))
def test_every_suite_bundle_loads(name):
    b = TaskBundle.load(name)
    assert b.name == name and b.prompt == SUITE[name]
    assert 60 <= b.reference.num_frames <= 120 and b.reference.fps == 30.0
    assert 1 <= len(b.collision) <= 12 and b.object_mesh.is_watertight
    assert b.provenance["seed"] == 0 and "self-consistency" in b.provenance["note"]
    assert np.all(b.reference.joints[:, [7, 8], 2] > 0.05)  # feet on, not in, the floor
    assert b.provenance["checks"]["FS"] < 1.0


def test_suite_is_small():
    root = builtin_tasks_dir()
    total = sum(p.stat().st_size for name in SUITE for p in (root / name).rglob("*") if p.is_file())
    assert total < 20 * 1024 * 1024
