"""Objective functions of the molecular-design task family, scored offline with RDKit alone.

The LaP³ paper (appendix H.3; tables 9, 15, 20) searches a molecule VAE's latent space for QED,
DRD2, HIV and SARS. The DRD2, HIV and SARS oracles are trained models (a DRD2 activity SVM, HIV
and SARS-CoV classifiers) whose model files are not available offline, so lap3 replaces them with
objectives that need nothing but RDKit (docs/tasks.md):

* ``"qed"``: quantitative estimate of drug-likeness (Bickerton et al., Nature Chem. 4, 90, 2012),
  ``rdkit.Chem.QED.qed``; range [0, 1].
* ``"plogp"``: penalised logP, Crippen logP - SA score - ring penalty, in the *unnormalised* form of
  GCPN (You et al., NeurIPS 2018) and MolDQN (Zhou et al., Sci. Rep. 2019); see
  :func:`penalized_logp`.
* seven goal-directed multi-property objectives (MPOs) of GuacaMol's v2 suite (Brown et al.,
  "GuacaMol: Benchmarking Models for de Novo Molecular Design", J. Chem. Inf. Model. 59, 1096,
  2019), reimplemented from ``guacamol/standard_benchmarks.py`` (github.com/BenevolentAI/guacamol,
  v0.5.5): the same targets, fingerprints (count-based Morgan ECFP4/ECFP6/FCFP4, atom pairs with
  maximum distance 10), Tanimoto similarity, score modifiers, molecular-formula (isomer) score and
  geometric-mean aggregation, so each gives GuacaMol's own value; range [0, 1].

Higher is better for every objective. A molecule that does not parse, an empty string, ``None``
or a molecule without heavy atoms scores ``WORST[objective]`` (GuacaMol's own "corrupt" score is
-1.0; 0.0 keeps the MPOs in [0, 1]), and so does a molecule whose score cannot be computed.
"""

from __future__ import annotations

import functools
import importlib.util
import math
import re
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rdkit import Chem, DataStructs, RDConfig, rdBase
from rdkit.Chem import QED, rdFingerprintGenerator, rdMolDescriptors

__all__ = [
    "CACHE_SIZE", "MPO_TARGETS", "OBJECTIVES", "PLOGP_FLOOR", "WORST", "canonical", "clear_cache",
    "penalized_logp", "score",
]

OBJECTIVES: tuple[str, ...] = (
    "qed", "plogp", "osimertinib_mpo", "fexofenadine_mpo", "ranolazine_mpo", "perindopril_mpo",
    "amlodipine_mpo", "sitagliptin_mpo", "zaleplon_mpo",
)

PLOGP_FLOOR = -100.0
"""Floor of penalised logP: invalid molecules score it and valid ones are clipped to it (plogP of
drug-like molecules lies in about [-30, 30]; the floor only keeps pathological values finite)."""

WORST: dict[str, float] = {name: (PLOGP_FLOOR if name == "plogp" else 0.0) for name in OBJECTIVES}

#: The GuacaMol target molecule of each MPO (SMILES exactly as in ``standard_benchmarks.py``).
MPO_TARGETS: dict[str, str] = {
    "osimertinib_mpo": "COc1cc(N(C)CCN(C)C)c(NC(=O)C=C)cc1Nc2nccc(n2)c3cn(C)c4ccccc34",
    "fexofenadine_mpo": "CC(C)(C(=O)O)c1ccc(cc1)C(O)CCCN2CCC(CC2)C(O)(c3ccccc3)c4ccccc4",
    "ranolazine_mpo": "COc1ccccc1OCC(O)CN2CCN(CC(=O)Nc3c(C)cccc3C)CC2",
    "perindopril_mpo": "O=C(OCC)C(NC(C(=O)N1C(C(=O)O)CC2CCCCC12)C)CCC",
    "amlodipine_mpo": r"Clc1ccccc1C2C(=C(/N/C(=C2/C(=O)OCC)COCCN)C)\C(=O)OC",
    "sitagliptin_mpo": "Fc1cc(c(F)cc1F)CC(N)CC(=O)N3Cc2nnc(n2CC3)C(F)(F)F",
    "zaleplon_mpo": "O=C(C)N(CC)C1=CC=CC(C2=CC=NC3=C(C=NN23)C#N)=C1",
}

CACHE_SIZE = 1 << 17
"""Entries of the in-memory score cache (least recently used evicted first)."""

_CACHE: OrderedDict[tuple[str, str], float] = OrderedDict()

Descriptor = Callable[[Chem.Mol], float]
Modifier = Callable[[float], float]


# ------------------------------------------------------------------ GuacaMol score modifiers --
@dataclass(frozen=True)
class Gaussian:
    """GuacaMol's ``GaussianModifier``: exp(-((x - mu) / sigma)^2 / 2)."""

    mu: float
    sigma: float

    def __call__(self, x: float) -> float:
        return float(np.exp(-0.5 * np.power((x - self.mu) / self.sigma, 2.0)))


@dataclass(frozen=True)
class MinGaussian:
    """GuacaMol's ``MinGaussianModifier``: 1 for x <= mu, a Gaussian decay above mu."""

    mu: float
    sigma: float

    def __call__(self, x: float) -> float:
        return Gaussian(self.mu, self.sigma)(max(x, self.mu))


@dataclass(frozen=True)
class MaxGaussian:
    """GuacaMol's ``MaxGaussianModifier``: 1 for x >= mu, a Gaussian decay below mu."""

    mu: float
    sigma: float

    def __call__(self, x: float) -> float:
        return Gaussian(self.mu, self.sigma)(min(x, self.mu))


@dataclass(frozen=True)
class Clipped:
    """GuacaMol's ``ClippedScoreModifier``: linear from (lower_x, low) to (upper_x, high), clipped."""

    upper_x: float
    lower_x: float = 0.0
    high: float = 1.0
    low: float = 0.0

    def __call__(self, x: float) -> float:
        slope = (self.high - self.low) / (self.upper_x - self.lower_x)
        intercept = self.high - slope * self.upper_x
        return float(np.clip(slope * x + intercept, self.low, self.high))


def _identity(x: float) -> float:
    """GuacaMol's default ``LinearModifier(slope=1)``."""
    return x


def geometric_mean(values: Sequence[float]) -> float:
    """GuacaMol's ``geometric_mean``: prod(values) ** (1 / len(values))."""
    return float(np.array(values, dtype=np.float64).prod() ** (1.0 / len(values)))


# -------------------------------------------------------- GuacaMol fingerprints and terms --
@functools.cache
def _fp_generator(fp_type: str) -> Any:
    """RDKit generators equal to GuacaMol's ``utils/fingerprints.py`` (count-based, unfolded):
    ECFP4/ECFP6 = ``GetMorganFingerprint(mol, 2 / 3)``, FCFP4 = the same with ``useFeatures=True``,
    AP = ``GetAtomPairFingerprint(mol, maxLength=10)``; the generators give the same elements."""
    if fp_type == "ECFP4":
        return rdFingerprintGenerator.GetMorganGenerator(radius=2)
    if fp_type == "ECFP6":
        return rdFingerprintGenerator.GetMorganGenerator(radius=3)
    if fp_type == "FCFP4":
        return rdFingerprintGenerator.GetMorganGenerator(
            radius=2, atomInvariantsGenerator=rdFingerprintGenerator.GetMorganFeatureAtomInvGen())
    if fp_type == "AP":
        return rdFingerprintGenerator.GetAtomPairGenerator(maxDistance=10)
    raise ValueError(f"fp_type must be one of ECFP4, ECFP6, FCFP4, AP; got {fp_type!r}")


def fingerprint(mol: Chem.Mol, fp_type: str) -> Any:
    """The sparse count fingerprint ``fp_type`` of ``mol``, as GuacaMol computes it."""
    return _fp_generator(fp_type).GetSparseCountFingerprint(mol)


@functools.cache
def _reference_fp(target: str, fp_type: str) -> Any:
    mol = Chem.MolFromSmiles(target)
    if mol is None:  # pragma: no cover - the targets are fixed, valid SMILES
        raise RuntimeError(f"similarity target {target!r} is not a valid molecule")
    return fingerprint(mol, fp_type)


@dataclass(frozen=True)
class Similarity:
    """GuacaMol's ``TanimotoScoringFunction`` before its modifier: Tanimoto to ``target``."""

    target: str
    fp_type: str

    def __call__(self, mol: Chem.Mol) -> float:
        ref = _reference_fp(self.target, self.fp_type)
        return float(DataStructs.TanimotoSimilarity(fingerprint(mol, self.fp_type), ref))


def parse_formula(formula: str) -> list[tuple[str, int]]:
    """GuacaMol's ``parse_molecular_formula``: ``"C2H4O"`` -> ``[("C", 2), ("H", 4), ("O", 1)]``."""
    return [(el, int(n) if n else 1) for el, n in re.findall(r"([A-Z][a-z]*)(\d*)", formula)]


@dataclass(frozen=True)
class Isomer:
    """GuacaMol's ``IsomerScoringFunction`` (geometric mean): closeness to a molecular formula.

    The geometric mean of Gaussian(mu=n_e, sigma=1) of the count of every element e of the formula
    (hydrogens included) and Gaussian(mu=total, sigma=2) of the total atom count with hydrogens.
    """

    formula: str

    def __call__(self, mol: Chem.Mol) -> float:
        elements = parse_formula(self.formula)
        with_h = Chem.AddHs(mol)
        symbols = [atom.GetSymbol() for atom in with_h.GetAtoms()]
        scores = [Gaussian(n, 1.0)(symbols.count(el)) for el, n in elements]
        scores.append(Gaussian(sum(n for _, n in elements), 2.0)(with_h.GetNumAtoms()))
        return geometric_mean(scores)


def _fluorines(mol: Chem.Mol) -> float:
    """GuacaMol's ``AtomCounter('F')``."""
    return float(sum(1 for atom in mol.GetAtoms() if atom.GetSymbol() == "F"))


def _logp(mol: Chem.Mol) -> float:
    """Crippen logP, what ``Descriptors.MolLogP`` computes."""
    return float(rdMolDescriptors.CalcCrippenDescriptors(mol)[0])


def _tpsa(mol: Chem.Mol) -> float:
    """Topological polar surface area, what ``Descriptors.TPSA`` computes."""
    return float(rdMolDescriptors.CalcTPSA(mol))


def _rings(mol: Chem.Mol) -> float:
    return float(rdMolDescriptors.CalcNumRings(mol))


def _aromatic_rings(mol: Chem.Mol) -> float:
    return float(rdMolDescriptors.CalcNumAromaticRings(mol))


Term = tuple[Descriptor, Modifier]


@functools.cache
def mpo_terms(name: str) -> tuple[Term, ...]:
    """The (descriptor, modifier) terms of the GuacaMol MPO ``name``, in GuacaMol's order.

    From ``standard_benchmarks.py``: ``hard_osimertinib``, ``hard_fexofenadine``, ``ranolazine_mpo``
    (the v2 version, with TPSA), ``perindopril_rings``, ``amlodipine_rings``,
    ``sitagliptin_replacement`` and ``zaleplon_with_other_formula``; all combine their terms by a
    geometric mean (``GeometricMeanScoringFunction``).
    """
    t = MPO_TARGETS[name]
    if name == "osimertinib_mpo":
        return ((Similarity(t, "FCFP4"), Clipped(upper_x=0.8)),
                (Similarity(t, "ECFP6"), MinGaussian(0.85, 0.1)),
                (_tpsa, MaxGaussian(100.0, 10.0)),
                (_logp, MinGaussian(1.0, 1.0)))
    if name == "fexofenadine_mpo":
        return ((Similarity(t, "AP"), Clipped(upper_x=0.8)),
                (_tpsa, MaxGaussian(90.0, 10.0)),
                (_logp, MinGaussian(4.0, 1.0)))
    if name == "ranolazine_mpo":
        return ((Similarity(t, "AP"), Clipped(upper_x=0.7)),
                (_logp, MaxGaussian(7.0, 1.0)),
                (_fluorines, Gaussian(1.0, 1.0)),
                (_tpsa, MaxGaussian(95.0, 20.0)))
    if name == "perindopril_mpo":
        return ((Similarity(t, "ECFP4"), _identity),
                (_aromatic_rings, Gaussian(2.0, 0.5)))
    if name == "amlodipine_mpo":
        return ((Similarity(t, "ECFP4"), _identity),
                (_rings, Gaussian(3.0, 0.5)))
    if name == "sitagliptin_mpo":  # dissimilar to sitagliptin, with its logP, TPSA and formula
        sitagliptin = Chem.MolFromSmiles(t)
        return ((Similarity(t, "ECFP4"), Gaussian(0.0, 0.1)),
                (_logp, Gaussian(_logp(sitagliptin), 0.2)),
                (_tpsa, Gaussian(_tpsa(sitagliptin), 5.0)),
                (Isomer("C16H15F6N5O"), _identity))
    if name == "zaleplon_mpo":  # similar to zaleplon, with another molecular formula
        return ((Similarity(t, "ECFP4"), _identity),
                (Isomer("C19H17N3O2"), _identity))
    raise ValueError(f"name must be one of {sorted(MPO_TARGETS)}; got {name!r}")


def _mpo(name: str) -> Descriptor:
    def scorer(mol: Chem.Mol) -> float:
        return geometric_mean([modifier(descriptor(mol)) for descriptor, modifier in mpo_terms(name)])

    scorer.__name__ = name
    return scorer


# ------------------------------------------------------------------------ QED and plogP --
def _contrib_dirs() -> list[Path]:
    dirs = [Path(RDConfig.RDContribDir)] if getattr(RDConfig, "RDContribDir", None) else []
    return [*dirs, Path(Chem.__file__).resolve().parent.parent / "Contrib"]


@functools.cache
def sascorer() -> ModuleType:
    """RDKit's Contrib ``SA_Score/sascorer.py`` (Ertl & Schuffenhauer, J. Cheminf. 1:8, 2009),
    imported from the installed wheel with its ``fpscores.pkl.gz`` fragment table."""
    for contrib in _contrib_dirs():
        path = contrib / "SA_Score" / "sascorer.py"
        if path.is_file() and (path.parent / "fpscores.pkl.gz").is_file():
            spec = importlib.util.spec_from_file_location("lap3_rdkit_sascorer", path)
            if spec is not None and spec.loader is not None:
                module = importlib.util.module_from_spec(spec)
                spec.loader.exec_module(module)
                return module
    raise ImportError("penalised logP needs RDKit's Contrib SA_Score/sascorer.py and fpscores.pkl.gz, "
                      f"not found under {[str(d) for d in _contrib_dirs()]}")


def ring_penalty(mol: Chem.Mol) -> float:
    """max(0, size of the largest ring - 6), ring sizes from RDKit's ring perception (SSSR)."""
    largest = max((len(ring) for ring in mol.GetRingInfo().AtomRings()), default=0)
    return float(max(0, largest - 6))


def penalized_logp(mol: Chem.Mol) -> float:
    """Penalised logP: Crippen logP - SA score - ring penalty, unnormalised, floored at PLOGP_FLOOR.

    The definition of the JT-VAE / GCPN line of molecule-optimisation papers (Kusner et al. 2017;
    Jin et al. 2018; You et al. 2018): ``Descriptors.MolLogP`` minus the Ertl-Schuffenhauer
    synthetic-accessibility score (RDKit Contrib ``sascorer``) minus max(0, largest ring size - 6).
    The terms are *not* standardised by their ZINC-250k means and deviations (JT-VAE's
    normalised variant); this is the raw sum that GCPN and MolDQN report.
    """
    value = _logp(mol) - float(sascorer().calculateScore(mol)) - ring_penalty(mol)
    return max(PLOGP_FLOOR, value)


def _qed(mol: Chem.Mol) -> float:
    return float(QED.qed(mol))


def _scorer(objective: str) -> Descriptor:
    if objective == "qed":
        return _qed
    if objective == "plogp":
        return penalized_logp
    if objective in MPO_TARGETS:
        return _mpo(objective)
    raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}; got {objective!r}")


# -------------------------------------------------------------------- parsing and scoring --
def _parse(smiles: object) -> Chem.Mol | None:
    """The RDKit molecule of ``smiles``, or None for anything that is not a non-empty valid SMILES."""
    if not isinstance(smiles, str) or not smiles:
        return None
    try:
        with rdBase.BlockLogs():
            return Chem.MolFromSmiles(smiles)
    except Exception:  # RDKit raises for some inputs (e.g. embedded NUL characters)
        return None


def canonical(smiles: str | None) -> str | None:
    """RDKit's canonical (isomeric) SMILES of ``smiles``, or None when it does not parse."""
    mol = _parse(smiles)
    if mol is None:
        return None
    try:
        with rdBase.BlockLogs():
            return str(Chem.MolToSmiles(mol))
    except Exception:
        return None


def clear_cache() -> None:
    """Empty the in-memory score cache."""
    _CACHE.clear()


def _score_one(smiles: str | None, objective: str, scorer: Descriptor) -> float:
    worst = WORST[objective]
    mol = _parse(smiles)
    if mol is None or mol.GetNumHeavyAtoms() == 0:
        return worst
    try:
        key = (objective, str(Chem.MolToSmiles(mol)))
    except Exception:
        return worst
    cached = _CACHE.get(key)
    if cached is not None:
        _CACHE.move_to_end(key)
        return cached
    # score the molecule of the canonical SMILES, so a cached value never depends on which
    # spelling of the molecule came first
    mol = Chem.MolFromSmiles(key[1]) or mol
    try:
        value = float(scorer(mol))
    except Exception:
        value = worst
    if not math.isfinite(value):
        value = worst
    _CACHE[key] = value
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return value


def score(smiles: Sequence[str | None], objective: str) -> NDArray[np.float64]:
    """Score a batch of SMILES on ``objective`` (one of ``OBJECTIVES``; higher is better).

    Args:
        smiles: the molecules; invalid or empty SMILES, None and molecules without heavy atoms
            score ``WORST[objective]``, and nothing raises for them (RDKit's messages are blocked).
        objective: the objective's name.

    Returns:
        The float64 scores, shape ``(len(smiles),)``. Scores are cached in memory by
        (objective, canonical SMILES), so a molecule seen before is not scored again.

    Raises:
        ValueError: ``objective`` is not one of ``OBJECTIVES``.
        TypeError: ``smiles`` is a single string rather than a sequence of them.
    """
    scorer = _scorer(objective)
    if isinstance(smiles, str):
        raise TypeError("smiles must be a sequence of SMILES strings, not a single string")
    out = np.empty(len(smiles), dtype=np.float64)
    with rdBase.BlockLogs():
        for i, s in enumerate(smiles):
            out[i] = _score_one(s, objective, scorer)
    return out
