"""Malformed and hostile inputs to every peer loader and to HOIMotion.load: a domain error
(a ValueError subclass naming the problem), never TypeError/IndexError/KeyError, never a pickle run."""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from zerohoi_env.formats import load_chois, load_generic, load_hoidiff
from zerohoi_env.formats.safe_pickle import UnsafePickleError
from zerohoi_env.io import write_npz_bytes
from zerohoi_env.motion import HOIMotion, MotionFormatError

FUZZ = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

arrays = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=6).map(np.array),
    st.integers(-3, 200).map(lambda n: np.zeros((abs(n) % 5, 24, 3))),
    st.integers(0, 4).map(lambda n: np.zeros((n, 22, 3, 2))),
    st.text(max_size=8).map(np.array),
    st.lists(st.text(max_size=3), max_size=3).map(lambda x: np.array(x, dtype=str)),
    st.just(np.zeros((2, 3), dtype=np.complex64)),
    st.just(np.array(True)),
)
keys = st.sampled_from(
    ["fps", "schema_version", "meta", "joints", "root_pos", "local_rot", "object_pos", "object_rot", "object_mesh", "global_jpos", "x"]
)


@FUZZ
@given(st.dictionaries(keys, arrays, max_size=6))
def test_motion_and_chois_npz_members_of_any_shape_and_type_give_domain_errors(tmp_path, members):
    path = tmp_path / "m.npz"
    path.write_bytes(write_npz_bytes(members))
    for load in (HOIMotion.load, load_chois, load_generic):
        try:
            load(path)
        except ValueError:
            pass


@FUZZ
@given(st.binary(max_size=300))
def test_random_bytes_give_domain_errors(tmp_path, blob):
    for name, load in (("m.npz", HOIMotion.load), ("c.npz", load_chois), ("results.npy", load_hoidiff), ("j.npz", load_generic)):
        path = tmp_path / name
        path.write_bytes(blob)
        with pytest.raises(ValueError):
            load(path)


def test_a_non_scalar_fps_in_a_motion_file_is_a_motion_format_error(tmp_path):
    members = {"schema_version": np.array(1), "fps": np.array([30.0, 30.0]), "joints": np.zeros((3, 24, 3))}
    (tmp_path / "m.npz").write_bytes(write_npz_bytes(members))
    with pytest.raises(MotionFormatError, match="fps: expected a scalar"):
        HOIMotion.load(tmp_path / "m.npz")


values = st.recursive(
    st.one_of(
        st.none(),
        st.integers(-5, 300),
        st.floats(allow_nan=True),
        st.text(max_size=12),
        st.integers(0, 3).map(lambda n: np.zeros((n, 22, 3, 4), dtype=np.float32)),
        st.integers(0, 3).map(lambda n: np.zeros((2, 1, 6, n))),
        st.just(np.array(["a", "b"])),
    ),
    lambda children: st.one_of(st.lists(children, max_size=3), st.dictionaries(st.text(max_size=4), children, max_size=3)),
    max_leaves=8,
)
hoidiff_keys = st.sampled_from(["motion", "motion_obj", "lengths", "obj_name", "text", "dataset", "num_samples", "num_repetitions"])


@FUZZ
@given(st.dictionaries(hoidiff_keys, values, max_size=8))
def test_hoidiff_dicts_of_any_content_give_domain_errors(tmp_path, data):
    data.setdefault("motion", np.zeros((2, 22, 3, 4), dtype=np.float32))
    data.setdefault("lengths", np.array([4, 3]))
    np.save(tmp_path / "results.npy", data, allow_pickle=True)
    try:
        load_hoidiff(tmp_path / "results.npy", mesh_dir=tmp_path)
    except ValueError:
        pass


class _Payload:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.mark.parametrize("where", ["text", "obj_name", "nested", "top"])
def test_no_pickled_payload_runs_wherever_it_hides(tmp_path, where):
    marker = tmp_path / "ran"
    payload = _Payload(marker)
    data = {"motion": np.zeros((1, 22, 3, 4)), "lengths": np.array([4])}
    if where == "nested":
        data["obj_name"] = [[{"x": [payload]}]]
    elif where == "top":
        data = payload
    else:
        data[where] = [payload]
    with open(tmp_path / "results.npy", "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "|O", "fortran_order": False, "shape": ()})
        fh.write(pickle.dumps(np.array(data, dtype=object) if where != "top" else data, protocol=2))
    with pytest.raises(UnsafePickleError, match="system"):
        load_hoidiff(tmp_path / "results.npy")
    assert not marker.exists()
