"""Pictures of molecules: a grid PNG with each molecule's score as its legend (RDKit's Cairo
drawer; no other imaging library)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

PANEL = 250
"""Pixels per molecule (square panels)."""


def draw_best(pairs: Iterable[Sequence[Any]], path: str | Path, title: str = "",
              k: int = 12) -> Path | None:
    """Draw the ``k`` best distinct molecules among ``(smiles, score)`` pairs pooled from
    several runs (each at its best score), best first; None when there are none."""
    pool: dict[str, float] = {}
    for smiles, score in pairs:
        pool[smiles] = max(float(score), pool.get(smiles, float("-inf")))
    if not pool:
        return None
    top = sorted(pool.items(), key=lambda kv: -kv[1])[:k]
    return draw_molecules([m for m, _ in top], [v for _, v in top], path, title=title)


def draw_molecules(smiles: Sequence[str], scores: Sequence[float] | None, path: str | Path,
                   title: str = "", per_row: int = 4) -> Path:
    """Write a PNG grid of ``smiles`` (empty or invalid ones drawn as empty panels) to ``path``.

    Raises:
        ValueError: for no molecules, or scores of another length.
    """
    from rdkit import Chem, rdBase
    from rdkit.Chem.Draw import rdMolDraw2D

    if not smiles:
        raise ValueError("smiles: nothing to draw")
    if scores is not None and len(scores) != len(smiles):
        raise ValueError(f"scores: {len(scores)} for {len(smiles)} molecules")
    with rdBase.BlockLogs():
        mols = [(Chem.MolFromSmiles(s) if s else None) or Chem.Mol() for s in smiles]
    legends = [(f"{title + ' ' if title else ''}{v:.3f}" if scores is not None else title)
               if m.GetNumAtoms() else "(empty molecule)"
               for m, v in zip(mols, scores if scores is not None else [0.0] * len(mols), strict=True)]
    cols = max(1, min(per_row, len(mols)))
    rows = -(-len(mols) // cols)
    d2d = rdMolDraw2D.MolDraw2DCairo(cols * PANEL, rows * PANEL, PANEL, PANEL)
    opts = d2d.drawOptions()
    opts.legendFontSize = 16  # type: ignore[assignment]  # an int property (stubs say otherwise)
    d2d.DrawMolecules(mols, legends=legends)
    d2d.FinishDrawing()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(d2d.GetDrawingText())
    return out
