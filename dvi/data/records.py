"""Small HDF5 files holding one dataclass each: `evaluate --resume`'s finished episodes.

Not artifacts (no provenance, never an input of a stage), but HDF5 all the same, so they are
written and read here like every other file: scalars as attributes, arrays (with a checksum)
and string lists as datasets, and a `schema` attribute checked on reading.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import h5py
import numpy as np


def write_dataclass(path: str | Path, schema: str, obj, **attrs) -> None:
    """Write dataclass instance `obj` to `path`, tagged `schema`, with extra root attributes `attrs`."""
    with h5py.File(path, "w") as f:
        f.attrs["schema"] = schema
        for key, value in attrs.items():
            f.attrs[key] = value
        for fld in fields(obj):
            value = getattr(obj, fld.name)
            if isinstance(value, np.ndarray):
                kwargs = {"fletcher32": True} if value.size and value.dtype.kind in "fiub" else {}
                f.create_dataset(fld.name, data=value, **kwargs)
            elif isinstance(value, list):
                f.create_dataset(fld.name, data=np.array([str(v) for v in value], dtype=h5py.string_dtype()))
            else:
                f.attrs[fld.name] = value


def read_dataclass(path: str | Path, schema: str, cls):
    """The `cls` instance of a file written by `write_dataclass` with `schema` (ValueError on anything else)."""
    with h5py.File(path, "r") as f:
        if f.attrs.get("schema") != schema:
            raise ValueError(f"{path} is not a {schema} file")
        kwargs = {}
        for fld in fields(cls):
            if fld.name in f:
                d = f[fld.name]
                kwargs[fld.name] = list(d.asstr()[()]) if d.dtype.kind == "O" else d[()]
            elif fld.name in f.attrs:
                v = f.attrs[fld.name]
                kwargs[fld.name] = v.item() if isinstance(v, np.generic) else v
    return cls(**kwargs)
