"""Checkpoint files: an optimiser's :meth:`~lap3.Optimizer.state_dict` as one ``.npz`` file.

Arrays are stored as NPZ arrays and everything else as a JSON string, and the file is read
with ``allow_pickle=False``: loading a checkpoint never executes code from the file.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from lap3.base import Optimizer

_ARRAYS = ("X", "values", "features")


def save_checkpoint(opt: Optimizer, path: str | os.PathLike[str]) -> Path:
    """Write ``opt``'s state to ``path`` (``.npz``), atomically; returns the path written."""
    state = opt.state_dict()
    meta = {k: v for k, v in state.items() if k not in _ARRAYS}
    arrays = {k: np.asarray(state[k]) for k in _ARRAYS if state.get(k) is not None}
    p = Path(path)
    if p.suffix != ".npz":
        p = p.with_suffix(".npz")
    tmp = p.with_name(p.name + ".tmp.npz")
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(tmp, **arrays)  # type: ignore[arg-type]
    os.replace(tmp, p)
    return p


def load_checkpoint(path: str | os.PathLike[str]) -> Optimizer:
    """Rebuild the optimiser saved by :func:`save_checkpoint` (resumes bit for bit).

    Raises:
        ValueError: naming the file, if it is not a readable lap3 checkpoint (missing, empty,
            truncated, another format, unknown entries, or a state that
            :meth:`~lap3.Optimizer.load_state_dict` refuses).
    """
    try:
        loaded = np.load(path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise ValueError("not an .npz archive")
        with loaded as data:
            extra = sorted(set(data.files) - {"meta", *_ARRAYS})
            if extra or "meta" not in data.files:
                raise ValueError(f"unexpected entries {extra}" if extra else "no 'meta' entry")
            meta = json.loads(str(data["meta"]))
            if not isinstance(meta, dict):
                raise ValueError("'meta' is not a JSON object")
            if set(meta) & set(_ARRAYS):
                raise ValueError(f"'meta' holds array entries {sorted(set(meta) & set(_ARRAYS))}")
            for k in _ARRAYS:
                meta[k] = data[k] if k in data.files else None
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        # json errors are ValueErrors too; an empty or truncated file is an EOFError or a
        # BadZipFile
        raise ValueError(f"checkpoint: {path} is not a lap3 checkpoint ({type(exc).__name__}: "
                         f"{exc})") from exc
    state: dict[str, Any] = meta
    try:
        return Optimizer.from_state_dict(state)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"checkpoint: {path}: {exc}") from exc
