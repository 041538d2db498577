"""A restricted unpickler for the published mjrl expert policies.

The files are pickles of `mjrl.policies.gaussian_mlp.MLP` objects from two mjrl
eras (an `FCNetwork` model with nested `torch.save` blobs, and an older `MuNet`
model with inline float lists). Nothing in them is executed: every `mjrl.*`
and `torch.nn.*` class becomes an inert placeholder that only records its
state, tensors are rebuilt as numpy arrays by dexvil's own functions, and any
other global (`os.system`, `builtins.eval`, an unknown module...) is refused
before it can be called.
"""

from __future__ import annotations

import io
import pickle
import warnings
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np

from dexvil.core.errors import DexvilError

WEIGHT_NAMES = ("W0", "b0", "W1", "b1", "W2", "b2", "log_std")
NORMALISER_NAMES = ("in_shift", "in_scale", "out_shift", "out_scale")


class UnsafePickleError(DexvilError, pickle.UnpicklingError):
    """The file asks for something an expert policy file never needs."""


class Inert:
    """Stands in for a class of the pickle; records what it was given, runs nothing."""

    qualified_name = "?"

    def __new__(cls, *args: Any, **kwargs: Any) -> Inert:
        return object.__new__(cls)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args = args
        self.state: Any = None

    def __setstate__(self, state: Any) -> None:
        self.state = state

    def __repr__(self) -> str:
        return f"<inert {self.qualified_name}>"


class _TensorBox(Inert):
    """A torch Parameter/Variable: holds the array; ignores autograd flags."""

    def __init__(self, data: Any = None, *args: Any, **kwargs: Any) -> None:
        super().__init__()
        self.array = _as_array(data)


def _as_array(value: Any) -> np.ndarray | None:
    if value is None or isinstance(value, np.ndarray):
        return value
    if isinstance(value, _TensorBox):
        return value.array
    raise UnsafePickleError(f"Expected a tensor, found {type(value).__name__}.")


def _float_storage(dtype: str) -> Callable[[list[float]], np.ndarray]:
    def storage(values: list[float]) -> np.ndarray:
        if not isinstance(values, list) or not all(isinstance(v, (int, float)) for v in values):
            raise UnsafePickleError("A tensor storage holds something other than numbers.")
        return np.asarray(values, dtype)

    return storage


def _rebuild_tensor(storage: np.ndarray, offset: int, size: tuple, stride: tuple, *_: Any) -> np.ndarray:
    """torch._utils._rebuild_tensor(_v2), as a numpy array copy."""
    if not isinstance(storage, np.ndarray) or storage.ndim != 1:
        raise UnsafePickleError("A tensor is not backed by a flat storage.")
    size, stride = tuple(int(s) for s in size), tuple(int(s) for s in stride)
    needed = offset + sum((n - 1) * s for n, s in zip(size, stride)) + 1 if all(size) else offset
    if offset < 0 or any(s < 0 for s in stride) or needed > storage.size:
        raise UnsafePickleError("A tensor reaches outside its storage.")
    view = np.lib.stride_tricks.as_strided(
        storage[offset:], shape=size, strides=[s * storage.itemsize for s in stride], writeable=False
    )
    return np.array(view)


def _load_storage_blob(blob: bytes) -> np.ndarray:
    """torch.storage._load_from_bytes: a legacy torch.save blob, read weights-only."""
    import torch

    if not isinstance(blob, bytes):
        raise UnsafePickleError("A storage blob is not bytes.")
    with warnings.catch_warnings():  # legacy blobs hold TypedStorage, which torch flags as deprecated
        warnings.simplefilter("ignore", UserWarning)
        storage = torch.load(io.BytesIO(blob), weights_only=True)
        if not isinstance(storage, torch.storage.TypedStorage):
            raise UnsafePickleError("A storage blob holds something other than a tensor storage.")
        return torch.empty(0, dtype=storage.dtype).set_(storage).numpy().copy()


def _dtype(spec: Any, *args: Any) -> np.dtype:
    dtype = np.dtype(spec, *args)
    if dtype.hasobject:
        raise UnsafePickleError("An array of Python objects is not allowed.")
    return dtype


def _numpy(name: str) -> Any:
    from numpy._core import multiarray

    return {"_reconstruct": multiarray._reconstruct, "scalar": multiarray.scalar}[name]


_REBUILDERS: dict[str, Callable[[], Any]] = {
    "collections.OrderedDict": lambda: OrderedDict,
    "numpy.ndarray": lambda: np.ndarray,
    "numpy.dtype": lambda: _dtype,
    "numpy.core.multiarray._reconstruct": lambda: _numpy("_reconstruct"),
    "numpy._core.multiarray._reconstruct": lambda: _numpy("_reconstruct"),
    "numpy.core.multiarray.scalar": lambda: _numpy("scalar"),
    "numpy._core.multiarray.scalar": lambda: _numpy("scalar"),
    "torch.FloatStorage": lambda: _float_storage("float32"),
    "torch.DoubleStorage": lambda: _float_storage("float64"),
    "torch._utils._rebuild_tensor": lambda: _rebuild_tensor,
    "torch._utils._rebuild_tensor_v2": lambda: _rebuild_tensor,
    "torch._utils._rebuild_parameter": lambda: _TensorBox,
    "torch.nn.parameter.Parameter": lambda: _TensorBox,
    "torch.autograd.variable.Variable": lambda: _TensorBox,
    "torch.storage._load_from_bytes": lambda: _load_storage_blob,
}

_INERT_PREFIXES = ("mjrl.", "torch.nn.modules.", "torch.nn.backends.")
_INERT_NAMES = ("torch._C._VariableFunctions",)


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file: io.BytesIO) -> None:
        super().__init__(file)
        self._inert_classes: dict[str, type[Inert]] = {}

    def find_class(self, module: str, name: str) -> Any:
        qualified = f"{module}.{name}"
        if qualified in _REBUILDERS:
            return _REBUILDERS[qualified]()
        if qualified == "builtins.getattr":
            return self._inert_getattr
        if qualified.startswith(_INERT_PREFIXES) or qualified in _INERT_NAMES:
            return self._inert_class(qualified)
        raise UnsafePickleError(f"Refused {qualified}: an expert policy file never needs it.")

    def persistent_load(self, pid: Any) -> Any:
        raise UnsafePickleError("Refused a persistent reference: an expert policy file never needs it.")

    def _inert_class(self, qualified: str) -> type[Inert]:
        if qualified not in self._inert_classes:
            self._inert_classes[qualified] = type(qualified, (Inert,), {"qualified_name": qualified})
        return self._inert_classes[qualified]

    def _inert_getattr(self, target: Any, name: Any) -> type[Inert]:
        """getattr(placeholder, "tanh") names a function (FCNetwork's nonlinearity); never a real lookup."""
        is_placeholder = isinstance(target, Inert) or (isinstance(target, type) and issubclass(target, Inert))
        if not is_placeholder or not isinstance(name, str) or not name.isidentifier() or name.startswith("_"):
            raise UnsafePickleError(f"Refused getattr({target!r}, {name!r}).")
        return self._inert_class(f"{target.qualified_name}.{name}")


def _state(obj: Any, what: str) -> dict[str, Any]:
    state = getattr(obj, "state", None)  # an object made by NEWOBJ without BUILD never ran __init__
    if not isinstance(obj, Inert) or not isinstance(state, dict):
        raise UnsafePickleError(f"The file holds no mjrl {what}.")
    return state


def read_mjrl_policy(data: bytes) -> dict[str, np.ndarray | None]:
    """The Gaussian MLP's weights and normalisers from an mjrl policy pickle.

    Returns float32 arrays named W0, b0, W1, b1, W2, b2, log_std (W as
    out × in) and in_shift, in_scale, out_shift, out_scale (None where the
    policy has no such normaliser).
    """
    try:
        policy = _RestrictedUnpickler(io.BytesIO(data)).load()
    except UnsafePickleError:
        raise
    except Exception as error:  # truncated or corrupt bytes: pickle raises many types
        raise UnsafePickleError(f"Not a readable policy pickle ({type(error).__name__}: {error}).") from error
    policy_state = _state(policy, "policy")
    model_state = _state(policy_state.get("model"), "model")
    params = [_as_array(p) for p in policy_state.get("trainable_params", [])]
    if len(params) != len(WEIGHT_NAMES) or any(p is None for p in params):
        raise UnsafePickleError(f"Expected {len(WEIGHT_NAMES)} trainable parameters, found {len(params)}.")
    weights: dict[str, np.ndarray | None] = {
        name: np.asarray(p, np.float32) for name, p in zip(WEIGHT_NAMES, params)
    }
    for name in NORMALISER_NAMES:
        value = _as_array(model_state.get(name))
        weights[name] = None if value is None else np.asarray(value, np.float32).ravel()
    _check_shapes(weights)
    return weights


def _check_shapes(weights: dict[str, np.ndarray | None]) -> None:
    w0, w1, w2 = weights["W0"], weights["W1"], weights["W2"]
    consistent = (
        w0.ndim == w1.ndim == w2.ndim == 2
        and w1.shape[1] == w0.shape[0]
        and w2.shape[1] == w1.shape[0]
        and weights["b0"].shape == (w0.shape[0],)
        and weights["b1"].shape == (w1.shape[0],)
        and weights["b2"].shape == weights["log_std"].shape == (w2.shape[0],)
    )
    sizes = {"in_shift": w0.shape[1], "in_scale": w0.shape[1], "out_shift": w2.shape[0], "out_scale": w2.shape[0]}
    if not consistent or any(
        weights[name] is not None and weights[name].shape != (size,) for name, size in sizes.items()
    ):
        raise UnsafePickleError("The policy's layer shapes do not fit together.")
