"""Torch modules, Adam optimisers and generators as plain arrays, and back (the methods' checkpoints).

A method that keeps state outside the stable-baselines3 model (the imitation learner and its fit,
PPO-Lagrangian's cost value network) writes it as named arrays with the ``pa10_gym.files``
helpers; these functions turn that state into ``{name: np.ndarray}`` and set it again from arrays
read as untrusted data, checking every entry (name, shape, dtype, finiteness) first.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from pa10_gym.errors import ConfigurationError

__all__ = [
    "ADAM_KEYS",
    "generator_array",
    "load_module_arrays",
    "load_optimizer_arrays",
    "module_arrays",
    "numpy_generator_state",
    "optimizer_arrays",
    "set_generator_array",
    "set_numpy_generator_state",
]

#: The per-parameter state entries of ``torch.optim.Adam`` (without ``amsgrad``).
ADAM_KEYS: tuple[str, ...] = ("step", "exp_avg", "exp_avg_sq")


def module_arrays(module) -> dict[str, np.ndarray]:
    """Every tensor of ``module.state_dict()``, copied to numpy, by its state-dict name."""
    return {name: tensor.detach().cpu().numpy().copy() for name, tensor in module.state_dict().items()}


def load_module_arrays(module, arrays: dict[str, np.ndarray], what: str) -> None:
    """Load ``arrays`` (as :func:`module_arrays` wrote them) into ``module``.

    Raises:
        ConfigurationError: naming ``what`` and the entry, for a missing or extra entry, a shape or
            dtype other than the module's, or a non-finite floating value.
    """
    import torch

    expected = module.state_dict()
    if set(arrays) != set(expected):
        raise ConfigurationError(f"{what} must hold exactly the entries {sorted(expected)}, got {sorted(arrays)}")
    loaded = {}
    for name, target in expected.items():
        value = np.asarray(arrays[name])
        dtype = target.detach().cpu().numpy().dtype
        if value.shape != tuple(target.shape) or value.dtype != dtype:
            raise ConfigurationError(
                f"{what}: {name} must be {dtype} of shape {tuple(target.shape)}, got {value.dtype} {value.shape}"
            )
        if value.dtype.kind == "f" and not np.all(np.isfinite(value)):
            raise ConfigurationError(f"{what}: {name} must be finite")
        loaded[name] = torch.from_numpy(value.copy())
    module.load_state_dict(loaded)


def _parameters(optimizer) -> list:
    return [p for group in optimizer.param_groups for p in group["params"]]


def optimizer_arrays(optimizer) -> dict[str, np.ndarray]:
    """The per-parameter state of an Adam ``optimizer`` as ``{"<index>.<key>": array}``.

    Only the parameters that got a gradient have a state (none before the first step). The
    hyper-parameters (``param_groups``) are not saved: the optimiser they are loaded into is built
    from the same configuration.
    """
    state = optimizer.state_dict()["state"]
    return {
        f"{index}.{key}": value.detach().cpu().numpy().copy()
        for index, entries in state.items()
        for key, value in entries.items()
    }


def load_optimizer_arrays(optimizer, arrays: dict[str, np.ndarray], what: str) -> None:
    """Set an Adam ``optimizer``'s per-parameter state from ``arrays`` (as :func:`optimizer_arrays` wrote them).

    Each entry is ``"<index>.<key>"``, ``index`` a parameter of the optimiser and ``key`` one of
    :data:`ADAM_KEYS`; a parameter present has all three.

    Raises:
        ConfigurationError: naming ``what`` and the entry, for an unknown or incomplete entry, a
            shape or dtype other than the parameter's (``step``: a float32 scalar), or a non-finite value.
    """
    import torch

    parameters = _parameters(optimizer)
    grouped: dict[int, dict[str, np.ndarray]] = {}
    for name, value in arrays.items():
        index, _, key = name.partition(".")
        if not index.isdigit() or int(index) >= len(parameters) or key not in ADAM_KEYS:
            raise ConfigurationError(
                f"{what}: entry {name!r} must be '<index>.<key>' with index < {len(parameters)} and key one of "
                f"{ADAM_KEYS}"
            )
        grouped.setdefault(int(index), {})[key] = np.asarray(value)
    state: dict[int, dict[str, Any]] = {}
    for index, entries in sorted(grouped.items()):
        if set(entries) != set(ADAM_KEYS):
            raise ConfigurationError(f"{what}: parameter {index} must have {ADAM_KEYS}, got {sorted(entries)}")
        parameter = parameters[index]
        dtype = parameter.detach().cpu().numpy().dtype
        for key in ADAM_KEYS:
            value = entries[key]
            shape, kind = ((), np.dtype(np.float32)) if key == "step" else (tuple(parameter.shape), dtype)
            if value.shape != shape or value.dtype != kind:
                raise ConfigurationError(
                    f"{what}: {index}.{key} must be {kind} of shape {shape}, got {value.dtype} {value.shape}"
                )
            if not np.all(np.isfinite(value)) or (key == "step" and value < 0):
                raise ConfigurationError(f"{what}: {index}.{key} must be finite (a step count >= 0)")
            state.setdefault(index, {})[key] = torch.from_numpy(value.copy())
    optimizer.load_state_dict({"state": state, "param_groups": optimizer.state_dict()["param_groups"]})


def generator_array(generator) -> np.ndarray:
    """The state of a ``torch.Generator`` as a uint8 array."""
    return generator.get_state().numpy().copy()


def set_generator_array(generator, value: np.ndarray, what: str) -> None:
    """Set a ``torch.Generator`` from :func:`generator_array`'s array.

    Raises:
        ConfigurationError: naming ``what``, for an array of another shape or dtype, or one the generator refuses.
    """
    import torch

    value = np.asarray(value)
    shape = tuple(generator.get_state().shape)
    if value.shape != shape or value.dtype != np.uint8:
        raise ConfigurationError(f"{what} must be uint8 of shape {shape}, got {value.dtype} {value.shape}")
    try:
        generator.set_state(torch.from_numpy(value.copy()))
    except RuntimeError as error:
        raise ConfigurationError(f"{what} is not a generator state ({error})") from None


def numpy_generator_state(rng: np.random.Generator) -> np.ndarray:
    """The state of a numpy ``Generator`` as a 0-d string array (its ``bit_generator.state`` in JSON)."""
    return np.array(json.dumps(rng.bit_generator.state))


def set_numpy_generator_state(rng: np.random.Generator, value: np.ndarray, what: str) -> None:
    """Set a numpy ``Generator`` from :func:`numpy_generator_state`'s array.

    Raises:
        ConfigurationError: naming ``what``, for a state of another bit generator or one it refuses.
    """
    value = np.asarray(value)
    if value.shape != () or value.dtype.kind != "U":
        raise ConfigurationError(f"{what} must be a 0-d string array, got {value.dtype} {value.shape}")
    try:
        state = json.loads(str(value))
        name = rng.bit_generator.state["bit_generator"]
        if not isinstance(state, dict) or state.get("bit_generator") != name:
            raise ValueError(f"the state must be one of {name}")
        rng.bit_generator.state = state
    except (ValueError, TypeError, KeyError, OverflowError) as error:
        raise ConfigurationError(f"{what} is not a generator state ({error})") from None
