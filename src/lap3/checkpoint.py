"""Checkpoint files: an optimiser's :meth:`~lap3.Optimizer.state_dict` as one ``.npz`` file.

Arrays are stored as NPZ arrays and everything else as a JSON string, and the file is read
with ``allow_pickle=False``: loading a checkpoint never executes code from the file.
"""

from __future__ import annotations

import json
import os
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
        ValueError: if the file is not a lap3 checkpoint.
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            meta: dict[str, Any] = json.loads(str(data["meta"]))
            for k in _ARRAYS:
                meta[k] = data[k] if k in data.files else None
    except (OSError, KeyError, ValueError) as exc:  # json errors are ValueErrors too
        raise ValueError(f"checkpoint: {path} is not a lap3 checkpoint ({exc})") from exc
    return Optimizer.from_state_dict(meta)
