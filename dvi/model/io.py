"""`dvi.model/1` files: weights as HDF5 datasets, config as JSON; no pickle anywhere.

Layout:
  attrs   schema = "dvi.model/1", model_config (JSON: {"architecture": {...}, "train": {...}}),
          model ("dvae" | "vae"), latent_dim, info (JSON: kernel sigma, timings, ...), + provenance
  weights/<state-dict key>   every parameter and buffer (float32), e.g. weights/trunk.0.0.weight
  standardise/mean, standardise/std   (18,) float64 column statistics of the training samples
  history/<name>   (E,) float64 per-epoch means: loss, dm, rec, kl, seconds
The network is rebuilt from `model_config` alone and every stored tensor must have
the shape that architecture expects.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import torch

from dvi.data.artifact import open_h5, put, write_h5
from dvi.data.schema import MODEL, SAMPLE_COLUMNS
from dvi.data.validate import FileCheck
from dvi.errors import ArtifactError, InputError
from dvi.model.dvae import DVAE, INPUT_DIM, MODEL_KINDS, Architecture
from dvi.model.train import TrainConfig, TrainedModel

#: No trained weight or buffer comes near this; a larger one is damage (files without checksums).
WEIGHT_BOUND = 1e6


def _arch_dict(arch: Architecture) -> dict[str, Any]:
    return {
        "kind": arch.kind,
        "latent_dim": arch.latent_dim,
        "input_dim": arch.input_dim,
        "hidden": list(arch.hidden),
        "whiten_momentum": arch.whiten_momentum,
    }


def _train_dict(config: TrainConfig) -> dict[str, Any]:
    d = asdict(config)
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


def save_model(
    path: str | Path,
    model: TrainedModel,
    inputs: Mapping[str, str | Path] | None = None,
    force: bool = False,
) -> None:
    """Write `model` as a `dvi.model/1` artifact (atomic; `inputs` are recorded with their SHA-256)."""
    state = model.network.state_dict()
    model_config = {"architecture": _arch_dict(model.arch), "train": _train_dict(model.config)}
    with write_h5(path, MODEL, model.config, inputs, force) as f:
        f.attrs["model_config"] = json.dumps(model_config, sort_keys=True)
        f.attrs["model"] = model.arch.kind
        f.attrs["latent_dim"] = int(model.arch.latent_dim)
        f.attrs["columns"] = json.dumps(list(SAMPLE_COLUMNS))
        f.attrs["info"] = json.dumps(dict(model.info.items()), sort_keys=True)
        g = f.create_group("weights")
        for key, tensor in state.items():
            put(g, key, tensor.detach().cpu().numpy(), compress=False)
        s = f.create_group("standardise")
        put(s, "mean", np.asarray(model.mean, dtype=np.float64))
        put(s, "std", np.asarray(model.std, dtype=np.float64))
        h = f.create_group("history")
        for key, values in model.history.items():
            put(h, key, np.asarray(values, dtype=np.float64))


def _parse_config(raw: Any, where: str) -> tuple[Architecture, TrainConfig]:
    try:
        cfg = json.loads(raw)
        a = cfg["architecture"]
        arch = Architecture(
            kind=str(a["kind"]),
            latent_dim=int(a["latent_dim"]),
            input_dim=int(a["input_dim"]),
            hidden=tuple(int(h) for h in a["hidden"]),
            whiten_momentum=float(a["whiten_momentum"]),
        )
        t = cfg["train"]
    except (TypeError, ValueError, KeyError, json.JSONDecodeError):
        raise ArtifactError(f"{where}: attribute 'model_config' is not a valid dvi.model/1 config") from None
    if arch.kind not in MODEL_KINDS:
        raise ArtifactError(f"{where}: unknown model kind {arch.kind!r}; expected {' or '.join(MODEL_KINDS)}")
    if arch.input_dim != INPUT_DIM:
        raise ArtifactError(f"{where}: model input is {arch.input_dim}-D; dvi samples are {INPUT_DIM}-D")
    if not 1 <= arch.latent_dim <= INPUT_DIM:
        raise ArtifactError(f"{where}: latent_dim {arch.latent_dim} is outside 1..{INPUT_DIM}")
    try:
        known = {f_.name for f_ in fields(TrainConfig)}
        config = TrainConfig(**{k: v for k, v in t.items() if k in known})
    except (TypeError, InputError) as exc:
        raise ArtifactError(f"{where}: stored training config is invalid ({exc})") from None
    if config.latent_dim != arch.latent_dim or config.model != arch.kind:
        raise ArtifactError(f"{where}: training config and architecture disagree on the model or latent_dim")
    return arch, config


def load_model(path: str | Path, check_stale: bool = True) -> TrainedModel:
    """Read a `dvi.model/1` file and rebuild its network (CPU, eval mode); `ArtifactError` if anything is off."""
    where = str(path)
    with open_h5(path, MODEL, check_stale=check_stale) as f:
        arch, config = _parse_config(f.attrs["model_config"], where)
        stored_dim = FileCheck(f, where).number("latent_dim", integer=True, default=arch.latent_dim)
        if stored_dim != arch.latent_dim:
            raise ArtifactError(
                f"{where}: attribute latent_dim {stored_dim} disagrees with its config ({arch.latent_dim})"
            )
        net = DVAE(arch)
        expected = net.state_dict()
        stored = f["weights"]
        if not isinstance(stored, h5py.Group):
            raise ArtifactError(f"{where}: 'weights' must be a group of datasets")
        missing = [k for k in expected if k not in stored]
        extra = [k for k in stored if k not in expected]
        if missing or extra:
            what = f"lacks weights {missing[:3]}" if missing else f"has unexpected weights {extra[:3]}"
            raise ArtifactError(f"{where} {what} for a {arch.kind} model with latent_dim {arch.latent_dim}")
        state = {}
        check = FileCheck(f, where)
        for key, ref in expected.items():
            ds = stored[key]
            shape = getattr(ds, "shape", None)
            if not isinstance(ds, h5py.Dataset) or tuple(shape or ()) != tuple(ref.shape):
                raise ArtifactError(
                    f"{where}: weights {key!r} have shape {shape}, expected {tuple(ref.shape)} "
                    f"for latent_dim {arch.latent_dim}"
                )
            arr = check.read(f"weights/{key}", tuple(ref.shape), "f")  # a bad checksum is one line, never garbage
            if not np.isfinite(arr).all():
                raise ArtifactError(f"{where}: weights {key!r} contain NaN or inf")
            if arr.size and np.abs(arr).max() > WEIGHT_BOUND:  # files from before checksums: damage shows here
                raise ArtifactError(
                    f"{where}: weights {key!r} hold values up to {np.abs(arr).max():.3g}; the file is damaged"
                )
            state[key] = torch.from_numpy(np.ascontiguousarray(arr, dtype=np.float32))
        net.load_state_dict(state)
        net.eval()
        c = FileCheck(f, where)
        mean = c.read("standardise/mean", (INPUT_DIM,), "f").astype(np.float64)
        std = c.read("standardise/std", (INPUT_DIM,), "f").astype(np.float64)
        if not (np.isfinite(mean).all() and np.isfinite(std).all() and (std > 0).all()):
            raise ArtifactError(f"{where}: standardise/mean and std must be finite ({INPUT_DIM},) with std > 0")
        history = {}
        if isinstance(f.get("history"), h5py.Group):
            for k in f["history"]:
                history[k] = FileCheck(f["history"], where).read(k, (None,), "f")
        try:
            info = json.loads(f.attrs.get("info", "{}"))
        except (TypeError, json.JSONDecodeError):
            info = {}
    return TrainedModel(arch, net, mean, std, config, history, info)
