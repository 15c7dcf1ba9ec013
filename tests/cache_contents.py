"""Shared by the tests that compare whole caches: every dataset and attribute of a file."""
from __future__ import annotations

from pathlib import Path

import h5py


def contents(path: Path) -> tuple[dict, dict]:
    """({dataset path: array}, {object path: {attribute: value}}) of every object in the file."""
    datasets, attrs = {}, {}
    with h5py.File(path, "r") as f:
        attrs["/"] = dict(f.attrs)

        def visit(name, obj):
            attrs[name] = dict(obj.attrs)
            if isinstance(obj, h5py.Dataset):
                datasets[name] = obj[()]

        f.visititems(visit)
    return datasets, attrs
