"""The restricted mjrl reader, piece by piece: tensors rebuilt from storages, placeholders, and every refusal.

Policy pickles are built here the way mjrl's were (a `mjrl.policies.gaussian_mlp.MLP` whose state holds
`trainable_params` and a `model` with normalisers), from classes of a stand-in `mjrl` module registered for
the test only, and read by the real reader; the published files are read too.
"""

import io
import pathlib
import pickle
import sys
import types
import warnings

import numpy as np
import pytest
import torch

from dexvil.experts import pickle_reader
from dexvil.experts.pickle_reader import UnsafePickleError, read_mjrl_policy

SHAPES = {"W0": (4, 3), "b0": (4,), "W1": (5, 4), "b1": (5,), "W2": (2, 5), "b2": (2,), "log_std": (2,)}


@pytest.fixture
def mjrl(monkeypatch):
    """A module named like mjrl's, with MLP and FCNetwork classes, so that pickle names them as mjrl did."""
    module = types.ModuleType("mjrl.policies.gaussian_mlp")

    class MLP:
        pass

    class FCNetwork:
        pass

    for cls in (MLP, FCNetwork):
        cls.__module__, cls.__qualname__ = module.__name__, cls.__name__
        setattr(module, cls.__name__, cls)
    for name in ("mjrl", "mjrl.policies"):
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
    monkeypatch.setitem(sys.modules, module.__name__, module)
    return module


def _weights(shapes=SHAPES, dtype=np.float64):
    rng = np.random.default_rng(0)
    return {name: rng.normal(size=shape).astype(dtype) for name, shape in shapes.items()}


def _policy_pickle(mjrl, params, normalisers=None):
    model = mjrl.FCNetwork()
    model.__dict__.update(layer_sizes=(3, 4, 5, 2), **(normalisers or {}))
    policy = mjrl.MLP()
    policy.__dict__.update(model=model, trainable_params=list(params), m=2)
    return pickle.dumps(policy, protocol=4)


def test_a_policy_pickle_reads_as_float32_weights_and_normalisers(mjrl):
    weights = _weights()
    normalisers = {"in_shift": np.arange(3.0), "in_scale": np.ones((1, 3)), "out_shift": np.array([[0.5, -0.5]])}
    read = read_mjrl_policy(_policy_pickle(mjrl, weights.values(), normalisers))
    assert list(read) == [*pickle_reader.WEIGHT_NAMES, *pickle_reader.NORMALISER_NAMES]
    for name, value in weights.items():
        assert read[name].dtype == np.float32 and read[name].shape == value.shape
        np.testing.assert_array_equal(read[name], value.astype(np.float32))
    np.testing.assert_array_equal(read["in_shift"], [0.0, 1.0, 2.0])
    assert read["in_scale"].shape == (3,) and read["in_scale"].dtype == np.float32  # raveled
    np.testing.assert_array_equal(read["out_shift"], np.float32([0.5, -0.5]))
    assert read["out_scale"] is None


@pytest.mark.parametrize("count", [6, 8])
def test_the_wrong_number_of_parameters_is_refused(mjrl, count):
    params = list(_weights().values())
    params = params[:count] if count < 7 else params + [np.zeros(2)]
    with pytest.raises(UnsafePickleError, match=f"^Expected 7 trainable parameters, found {count}\\.$"):
        read_mjrl_policy(_policy_pickle(mjrl, params))


def test_a_policy_without_parameters_is_refused(mjrl):
    policy = mjrl.MLP()
    model = mjrl.FCNetwork()
    model.__dict__.update(layer_sizes=(3, 4, 5, 2))
    policy.__dict__.update(model=model)
    with pytest.raises(UnsafePickleError, match="^Expected 7 trainable parameters, found 0\\.$"):
        read_mjrl_policy(pickle.dumps(policy, protocol=4))


def test_a_missing_parameter_is_refused(mjrl):
    params = list(_weights().values())
    params[3] = None
    with pytest.raises(UnsafePickleError, match="^Expected 7 trainable parameters, found 7\\.$"):
        read_mjrl_policy(_policy_pickle(mjrl, params))


@pytest.mark.parametrize("name, shape", [
    ("W0", (4, 3, 1)), ("W1", (5, 3)), ("W2", (2, 4)), ("b0", (3,)), ("b1", (4,)), ("b2", (3,)), ("log_std", (3,)),
    ("W1", (5,)), ("W2", (5,)),
])
def test_layers_that_do_not_fit_together_are_refused(mjrl, name, shape):
    weights = _weights()
    weights[name] = np.zeros(shape)
    with pytest.raises(UnsafePickleError, match="^The policy's layer shapes do not fit together\\.$"):
        read_mjrl_policy(_policy_pickle(mjrl, weights.values()))


@pytest.mark.parametrize("name, size", [("in_shift", 4), ("in_scale", 2), ("out_shift", 3), ("out_scale", 1)])
def test_normalisers_of_the_wrong_size_are_refused(mjrl, name, size):
    with pytest.raises(UnsafePickleError, match="layer shapes do not fit together"):
        read_mjrl_policy(_policy_pickle(mjrl, _weights().values(), {name: np.zeros(size)}))
    fitting = {"in_shift": 3, "in_scale": 3, "out_shift": 2, "out_scale": 2}[name]
    assert read_mjrl_policy(_policy_pickle(mjrl, _weights().values(), {name: np.zeros(fitting)}))[name].shape == (
        fitting,)


def test_a_policy_without_an_mjrl_model_is_refused(mjrl):
    policy = mjrl.MLP()
    policy.__dict__.update(model={"in_shift": None}, trainable_params=[])
    with pytest.raises(UnsafePickleError, match="^The file holds no mjrl model\\.$"):
        read_mjrl_policy(pickle.dumps(policy, protocol=4))
    with pytest.raises(UnsafePickleError, match="^The file holds no mjrl policy\\.$"):
        read_mjrl_policy(pickle.dumps({"model": 1}, protocol=4))


def test_unreadable_bytes_name_the_error():
    with pytest.raises(UnsafePickleError, match=r"^Not a readable policy pickle \(EOFError: "):
        read_mjrl_policy(b"")
    with pytest.raises(UnsafePickleError, match=r"^Not a readable policy pickle \(UnpicklingError: "):
        read_mjrl_policy(b"\x80\x02not a pickle")


def test_rebuild_tensor_reads_views_of_a_flat_storage():
    storage = np.arange(10, dtype=np.float32)
    rebuilt = pickle_reader._rebuild_tensor(storage, 2, (2, 3), (3, 1))
    np.testing.assert_array_equal(rebuilt, [[2, 3, 4], [5, 6, 7]])
    np.testing.assert_array_equal(pickle_reader._rebuild_tensor(storage, 1, (3, 2), (1, 3), False, None),
                                  [[1, 4], [2, 5], [3, 6]])  # a transposed view; extra arguments ignored
    exact = pickle_reader._rebuild_tensor(storage, 4, (2, 3), (3, 1))  # reaches the storage's last element
    np.testing.assert_array_equal(exact, [[4, 5, 6], [7, 8, 9]])
    assert rebuilt.flags.writeable and rebuilt.base is None, "a copy, not a view of the file's storage"
    rebuilt[0, 0] = -1.0
    assert storage[2] == 2.0
    empty = pickle_reader._rebuild_tensor(storage, 10, (0, 3), (3, 1))
    assert empty.shape == (0, 3)
    np.testing.assert_array_equal(pickle_reader._rebuild_tensor(storage, 9, (), ()), 9.0)
    # An empty tensor reads nothing, whatever its other dimensions' strides would reach.
    assert pickle_reader._rebuild_tensor(storage, 0, (0, 5), (1, 3)).shape == (0, 5)
    # A stride of 0 (torch's expand) repeats an element.
    np.testing.assert_array_equal(pickle_reader._rebuild_tensor(storage, 7, (2, 3), (0, 1)), [[7, 8, 9], [7, 8, 9]])


@pytest.mark.parametrize("offset, size, stride", [(5, (2, 3), (3, 1)), (-1, (2,), (1,)), (0, (2,), (-1,)),
                                                  (0, (11,), (1,)), (8, (1, 2, 2), (1, 1, 1))])
def test_rebuild_tensor_refuses_to_reach_outside_its_storage(offset, size, stride):
    with pytest.raises(UnsafePickleError, match="^A tensor reaches outside its storage\\.$"):
        pickle_reader._rebuild_tensor(np.arange(10, dtype=np.float32), offset, size, stride)


def test_rebuild_tensor_needs_a_flat_array_storage():
    for storage in ([1.0, 2.0], np.zeros((2, 2))):
        with pytest.raises(UnsafePickleError, match="^A tensor is not backed by a flat storage\\.$"):
            pickle_reader._rebuild_tensor(storage, 0, (2,), (1,))


def test_float_storages_keep_their_precision_and_hold_numbers_only():
    double = pickle_reader._float_storage("float64")([1, 2.5, 1e-300])
    assert double.dtype == np.float64 and double.tolist() == [1.0, 2.5, 1e-300]
    single = pickle_reader._float_storage("float32")([0.1])
    assert single.dtype == np.float32 and single[0] == np.float32(0.1)
    assert pickle_reader._float_storage("float32")([]).shape == (0,)
    for values in (["1"], (1.0, 2.0), [1.0, None]):
        with pytest.raises(UnsafePickleError, match="^A tensor storage holds something other than numbers\\.$"):
            pickle_reader._float_storage("float32")(values)


def _saved(value) -> bytes:
    buffer = io.BytesIO()
    torch.save(value, buffer)
    return buffer.getvalue()


def test_legacy_storage_blobs_are_read_weights_only():
    with warnings.catch_warnings():  # the legacy storage class that mjrl's torch.save blobs hold
        warnings.simplefilter("ignore", UserWarning)
        typed = _saved(torch.storage.TypedStorage([0.0, 1.0, 2.5], dtype=torch.float32))
        double = _saved(torch.storage.TypedStorage([1e-300], dtype=torch.float64))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the reader silences torch's deprecation warning itself
        array = pickle_reader._load_storage_blob(typed)
    assert array.dtype == np.float32 and array.tolist() == [0.0, 1.0, 2.5]
    assert pickle_reader._load_storage_blob(double).tolist() == [1e-300]
    with pytest.raises(UnsafePickleError, match="^A storage blob is not bytes\\.$"):
        pickle_reader._load_storage_blob(bytearray(typed))
    with pytest.raises(UnsafePickleError, match="^A storage blob holds something other than a tensor storage"):
        pickle_reader._load_storage_blob(_saved(torch.zeros(2)))


class _Touches:
    """Unpickling this (outside weights-only loading) touches a file."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return pathlib.Path.touch, (pathlib.Path(self.path),)


def test_a_storage_blob_runs_nothing(tmp_path):
    marker = tmp_path / "touched"
    blob = _saved(_Touches(marker))
    with pytest.raises(pickle.UnpicklingError):
        pickle_reader._load_storage_blob(blob)
    assert not marker.exists()


def test_tensor_boxes_and_arrays():
    box = pickle_reader._TensorBox(np.ones(2), True, None)
    assert pickle_reader._as_array(box) is box.array and box.args == () and box.state is None
    assert pickle_reader._TensorBox().array is None
    array = np.zeros(3)
    assert pickle_reader._as_array(array) is array and pickle_reader._as_array(None) is None
    with pytest.raises(UnsafePickleError, match="^Expected a tensor, found list\\.$"):
        pickle_reader._as_array([1.0])


def test_inert_placeholders_record_and_run_nothing():
    placeholder = pickle_reader.Inert(1, 2, key=3)
    assert placeholder.args == (1, 2) and placeholder.state is None
    placeholder.__setstate__({"a": 1})
    assert placeholder.state == {"a": 1}
    assert repr(placeholder) == "<inert ?>"
    assert type(pickle_reader.Inert.__new__(pickle_reader.Inert, 1, x=2)) is pickle_reader.Inert


def test_dtypes_and_numpy_rebuilders():
    assert pickle_reader._dtype("f4") == np.float32 and pickle_reader._dtype("i8", False, True) == np.int64
    assert pickle_reader._dtype([("a", "u1"), ("b", "f8")], True).itemsize == 16, "align is passed on"
    with pytest.raises(UnsafePickleError, match="^An array of Python objects is not allowed\\.$"):
        pickle_reader._dtype("O")
    with pytest.raises(UnsafePickleError, match="objects is not allowed"):
        pickle_reader._dtype([("a", "f4"), ("b", "O")])
    from numpy._core import multiarray

    assert pickle_reader._numpy("_reconstruct") is multiarray._reconstruct
    assert pickle_reader._numpy("scalar") is multiarray.scalar
    scalar = pickle.loads(pickle.dumps(np.float64(2.5), protocol=4))
    assert scalar == 2.5


def _unpickler():
    return pickle_reader._RestrictedUnpickler(io.BytesIO(b""))


def test_inert_classes_are_made_once_per_name_and_named_after_it():
    unpickler = _unpickler()
    first = unpickler.find_class("mjrl.utils", "Net")
    assert first is unpickler.find_class("mjrl.utils", "Net") and first.qualified_name == "mjrl.utils.Net"
    assert issubclass(first, pickle_reader.Inert) and first.__name__ == "mjrl.utils.Net"
    assert repr(first()) == "<inert mjrl.utils.Net>"
    assert unpickler.find_class("mjrl.utils", "Other") is not first
    assert unpickler.find_class("torch._C", "_VariableFunctions").qualified_name == "torch._C._VariableFunctions"
    assert unpickler.find_class("collections", "OrderedDict") is __import__("collections").OrderedDict
    assert unpickler.find_class("torch._utils", "_rebuild_tensor_v2") is pickle_reader._rebuild_tensor


def test_getattr_names_a_function_of_a_placeholder_only():
    unpickler = _unpickler()
    getattr_ = unpickler.find_class("builtins", "getattr")
    backend = unpickler.find_class("torch.nn.backends.thnn", "backend")
    tanh = getattr_(backend, "tanh")
    assert tanh.qualified_name == "torch.nn.backends.thnn.backend.tanh" and issubclass(tanh, pickle_reader.Inert)
    assert getattr_(backend(), "relu").qualified_name == "torch.nn.backends.thnn.backend.relu"
    assert getattr_(backend, "tanh") is tanh
    for target, name in ((backend, "_private"), (backend, "not an identifier"), (backend, 3), (np, "tanh"),
                         ("mjrl", "tanh")):
        with pytest.raises(UnsafePickleError, match=r"^Refused getattr\("):
            getattr_(target, name)


def test_persistent_ids_are_refused():
    with pytest.raises(UnsafePickleError, match="^Refused a persistent reference: an expert policy file never"):
        _unpickler().persistent_load("storage")


def test_published_door_expert_sizes(experts_dir):
    weights = read_mjrl_policy((experts_dir / "hand_dapg/door-v0.pickle").read_bytes())
    assert {name: None if value is None else value.shape for name, value in weights.items()} == {
        "W0": (32, 39), "b0": (32,), "W1": (32, 32), "b1": (32,), "W2": (28, 32), "b2": (28,), "log_std": (28,),
        "in_shift": (39,), "in_scale": (39,), "out_shift": (28,), "out_scale": (28,)}


def test_an_mjrl_object_pickled_without_its_state_is_refused_in_one_sentence():
    from dexvil.experts.pickle_reader import UnsafePickleError, read_mjrl_policy

    # NEWOBJ without BUILD: the placeholder's __init__ never runs, so it has no state at all.
    with pytest.raises(UnsafePickleError, match=r"^The file holds no mjrl policy\.$"):
        read_mjrl_policy(b"\x80\x02cmjrl.policies.gaussian_mlp\nMLP\n)\x81.")
