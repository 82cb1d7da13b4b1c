"""Molecular design as a task (appendix H.3, tables 9, 15, 20; docs/tasks.md §11).

Two search spaces, both with an N(0, I) prior:

* ``mol-<objective>``: the 32-d latent of lap3's SELFIES VAE (:mod:`lap3.molecules.decoder`);
  a point decodes greedily to one molecule. This is the paper's setting (it used hgraph2graph's
  latent, which cannot be downloaded here).
* ``mol-<objective>-strings`` (table 20, "without the learned latent"): 50 positions over
  :data:`STRING_SYMBOLS` as logits; position t takes the symbol with the largest logit, and the
  string decodes with SELFIES, so that every point is a molecule.

The return of a point is the objective's score of its molecule (higher is better; an empty
molecule scores :data:`lap3.molecules.objectives.WORST`). ``latent="fingerprint"`` returns the
decoded molecule's Morgan fingerprint (radius 2, 512 bits) as the partition features (Φs);
``latent="none"`` partitions on the searched coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from lap3.space import FloatArray
from lap3.tasks.base import GaussianPlan

PREFIX = "mol-"
SEARCH_SPACES = ("latent", "strings")
LATENTS = ("none", "fingerprint")
STRING_SYMBOLS = ("[C]", "[=C]", "[Ring1]", "[=Branch1]", "[Branch1]", "[N]", "[=O]", "[O]", "[=N]",
                  "[nop]")
"""The 10 symbols of the string space: the nine most frequent SELFIES symbols of the first 20,000
MOSES training molecules, in that order, and ``[nop]`` (skipped when decoding, so that a string
can be a short molecule)."""
STRING_LENGTH = 50
FINGERPRINT_BITS = 512
BUDGETS = {"qed": 1000}
"""Queries per run (appendix H.3: 1000 for QED, 4000 for the other objectives)."""
OTHER_BUDGET = 4000


@lru_cache(maxsize=4)
def _decoder(path: str | None) -> Any:
    from lap3.molecules.decoder import Decoder

    return Decoder.load(path)


@dataclass(eq=False)
class MoleculeObjective(GaussianPlan):
    """One objective in one search space, as a planning task and a batched objective.

    Attributes:
        objective: One of :data:`lap3.molecules.objectives.OBJECTIVES`.
        search: ``"latent"`` (the VAE's) or ``"strings"`` (SELFIES logits).
        latent: The partition features: ``"none"`` or ``"fingerprint"``.
        weights: Another model's ``.npz`` (from ``python -m lap3.molecules.train``); None: the
            shipped one.
    """

    family: ClassVar[str] = "molecules"

    objective: str
    search: str = "latent"
    latent: str = "none"
    weights: str | None = None
    sigma0: float = 1.0
    horizon: int = field(init=False, default=1)
    action_dim: int = field(init=False, default=32)
    vectorized: bool = field(init=False, default=True)
    optimum: float | None = field(init=False, default=None)
    default_budget: int = field(init=False, default=OTHER_BUDGET)
    default_batch: int = field(init=False, default=20)

    def __post_init__(self) -> None:
        from lap3.molecules.objectives import OBJECTIVES

        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective: unknown {self.objective!r}; choose from {', '.join(OBJECTIVES)}")
        if self.search not in SEARCH_SPACES:
            raise ValueError(f"search: expected one of {', '.join(SEARCH_SPACES)}, got {self.search!r}")
        if self.latent not in LATENTS:
            raise ValueError(f"latent: expected one of {', '.join(LATENTS)}, got {self.latent!r}")
        if self.search == "latent":
            self.action_dim = int(_decoder(self.weights).latent_dim)  # fails early without weights
        else:
            self.horizon, self.action_dim = STRING_LENGTH, len(STRING_SYMBOLS)
        self.default_budget = BUDGETS.get(self.objective, OTHER_BUDGET)

    @property
    def partition_latent(self) -> str:
        """The LaP3 ``latent`` option: ``"features"`` with fingerprints, else ``"x"``."""
        return "features" if self.latent == "fingerprint" else "x"

    def initial_state(self) -> None:
        return None

    def _flat(self, X: Any) -> FloatArray:
        X = np.asarray(X, dtype=float).reshape(-1, self.dim)
        if not np.all(np.isfinite(X)):
            raise ValueError("plans: coordinates must be finite")
        return X

    def smiles(self, X: Any) -> list[str]:
        """The molecules of points X (n, dim) (or (n, H, A)); "" for an empty molecule."""
        X = self._flat(X)
        if self.search == "latent":
            return list(_decoder(self.weights).smiles(X))
        from lap3.molecules.data import decode_selfies

        idx = np.argmax(X.reshape(len(X), self.horizon, self.action_dim), axis=2)
        return decode_selfies(["".join(STRING_SYMBOLS[i] for i in row) for row in idx])

    def _fingerprints(self, smiles: list[str]) -> FloatArray:
        from rdkit import Chem, DataStructs, rdBase
        from rdkit.Chem import rdFingerprintGenerator

        gen = rdFingerprintGenerator.GetMorganGenerator(radius=2, fpSize=FINGERPRINT_BITS)
        out = np.zeros((len(smiles), FINGERPRINT_BITS))
        with rdBase.BlockLogs():
            for i, s in enumerate(smiles):
                mol = Chem.MolFromSmiles(s) if s else None
                if mol is not None:
                    DataStructs.ConvertToNumpyArray(gen.GetFingerprint(mol), out[i])
        return out

    def evaluate(self, state: Any, action_seqs: Any) -> tuple[FloatArray, FloatArray | None]:
        """Scores (B,) of the points' molecules, and fingerprints (B, 512) or None."""
        from lap3.molecules.objectives import score

        smiles = self.smiles(action_seqs)
        values = np.asarray(score(smiles, self.objective), dtype=float)
        return values, (self._fingerprints(smiles) if self.latent == "fingerprint" else None)

    def __call__(self, X: Any) -> tuple[FloatArray, FloatArray | None]:
        return self.evaluate(None, X)

    def outcome(self, plan: Any) -> dict[str, float]:
        """``return`` (the score), ``success`` (a non-empty valid molecule), ``atoms``."""
        return self._outcome(self.smiles(plan)[0])

    def _outcome(self, s: str) -> dict[str, float]:
        from lap3.molecules.objectives import canonical, score

        c = canonical(s) if s else None
        atoms = 0.0
        if c:
            from rdkit import Chem

            atoms = float(Chem.MolFromSmiles(c).GetNumHeavyAtoms())
        return {"return": float(score([s], self.objective)[0]), "success": float(bool(c) and atoms > 0),
                "atoms": atoms}

    def describe(self, plan: Any) -> str:
        s = self.smiles(plan)[0]
        out = self._outcome(s)
        return f"{self.objective} {out['return']:.4f}: {s or '(empty molecule)'}"

    def save_plan(self, plan: Any, path: str | Path) -> Path:
        """Write the plan's molecule to ``path``: SMILES (one line), or a picture for ``.png``."""
        p = Path(path)
        if p.suffix.lower() == ".png":
            return self.plot(plan, p)
        p.write_text(self.smiles(plan)[0] + "\n")
        return p

    def top_molecules(self, X: Any, values: Any, k: int = 12) -> list[tuple[str, float]]:
        """The ``k`` best distinct molecules (canonical SMILES, score) among evaluated points X
        with their returns ``values``, best first."""
        from lap3.molecules.objectives import canonical

        order = np.argsort(-np.nan_to_num(np.asarray(values, float), nan=-np.inf), kind="stable")
        X = self._flat(X)
        out: list[tuple[str, float]] = []
        seen: set[str] = set()
        for start in range(0, len(order), 256):  # decode in chunks until k distinct are found
            idx = order[start:start + 256]
            for i, s in zip(idx, self.smiles(X[idx]), strict=True):
                c = canonical(s) if s else None
                if c and c not in seen:
                    seen.add(c)
                    out.append((c, float(values[i])))
                    if len(out) == k:
                        return out
        return out

    def trial_artifacts(self, episode: Any, k: int = 5) -> dict[str, Any]:
        """What the runner stores with a trial: ``top``, its ``k`` best distinct molecules as
        ``[smiles, score]`` pairs (``lap3 report`` draws them)."""
        hist = episode.result.history
        return {"top": [[s, v] for s, v in self.top_molecules(hist.X, hist.values, k)]}

    def save_episode(self, episode: Any, path: str | Path, k: int = 12) -> Path:
        """The run's ``k`` best distinct molecules: a picture grid for ``.png``, else one
        ``SMILES score`` line each."""
        hist = episode.result.history
        top = self.top_molecules(hist.X, hist.values, k)
        p = Path(path)
        if p.suffix.lower() == ".png":
            from lap3.molecules.pictures import draw_molecules

            return draw_molecules([s for s, _ in top], [v for _, v in top], p, title=self.objective)
        p.write_text("".join(f"{s} {v:.6g}\n" for s, v in top))
        return p

    def plot(self, plan: Any, path: str | Path, title: str = "") -> Path:
        """Draw the plan's molecule as a PNG (RDKit)."""
        from lap3.molecules.pictures import draw_molecules

        s = self.smiles(plan)[0]
        out = self._outcome(s)
        return draw_molecules([s], [out["return"]], path, title=title or self.objective)


def molecule_task_names() -> list[str]:
    """``mol-<objective>`` and ``mol-<objective>-strings`` for every objective."""
    from lap3.molecules.objectives import OBJECTIVES

    return [PREFIX + o for o in OBJECTIVES] + [f"{PREFIX}{o}-strings" for o in OBJECTIVES]


def make_molecule_task(name: str, **kwargs: Any) -> MoleculeObjective:
    """Build ``mol-<objective>[-strings]`` (kwargs: :class:`MoleculeObjective`'s options)."""
    if not name.startswith(PREFIX):
        raise ValueError(f"task: expected mol-<objective>[-strings], got {name!r}")
    rest = name[len(PREFIX):]
    if rest.endswith("-strings"):
        return MoleculeObjective(objective=rest[: -len("-strings")], search="strings", **kwargs)
    return MoleculeObjective(objective=rest, **kwargs)
