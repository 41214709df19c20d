"""The tensors of a stable-baselines3 model zip, for tests that compare two trained models bit for bit."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import torch


def model_tensors(model: Path) -> dict[str, object]:
    """Every entry of a model zip's ``.pth`` files (weights and optimiser states), flattened by name."""
    flat: dict[str, object] = {}

    def walk(prefix: str, value) -> None:
        if isinstance(value, dict):
            for key, item in value.items():
                walk(f"{prefix}/{key}", item)
        elif isinstance(value, (list, tuple)):
            for key, item in enumerate(value):
                walk(f"{prefix}/{key}", item)
        else:
            flat[prefix] = value

    with zipfile.ZipFile(model) as archive:
        for name in archive.namelist():
            if name.endswith(".pth"):
                walk(name, torch.load(io.BytesIO(archive.read(name)), weights_only=True))
    return flat


def assert_same_model(ours: Path, theirs: Path) -> None:
    """Two model zips hold the same non-empty set of entries, every tensor equal bit for bit."""
    a, b = model_tensors(ours), model_tensors(theirs)
    assert a.keys() == b.keys() and a
    for name, value in b.items():
        if isinstance(value, torch.Tensor):
            assert torch.equal(a[name], value), name  # bitwise
        else:
            assert a[name] == value, name
