"""The MOSES molecules and their SELFIES tokens (the training data of lap3's molecule VAE).

The data are the MOSES benchmark's training split (Polykovskiy et al., "Molecular Sets (MOSES)",
Front. Pharmacol. 2020; about 1.58 M SMILES from ZINC), shipped inside the ``molsets`` wheel.
lap3 reads the compressed CSV through the wheel's file list: ``import moses`` would pull in the
package's old pinned dependencies, and nothing here needs them. The wheel is installed with
``pip install --no-deps molsets==0.3.1`` (``make test`` and ``make molecules`` do it).

SELFIES (Krenn et al., "Self-referencing embedded strings (SELFIES)", Mach. Learn.: Sci. Technol.
2020) make every token string decode to a valid molecule, so a decoder cannot produce an invalid
one (docs/tasks.md §11).
"""

from __future__ import annotations

import gzip
import importlib.metadata
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

SPLITS = ("train", "test", "test_scaffolds")
PAD, BOS, EOS = "<pad>", "<bos>", "<eos>"
SPECIALS = (PAD, BOS, EOS)
"""Token 0 pads, 1 starts a sequence, 2 ends it; SELFIES symbols follow, sorted."""


def moses_csv(split: str = "train") -> Path:
    """Path of a MOSES split's ``.csv.gz`` inside the installed ``molsets`` wheel.

    Raises:
        ValueError: for an unknown split.
        ImportError: when the wheel is not installed (with the install command).
    """
    if split not in SPLITS:
        raise ValueError(f"split: expected one of {', '.join(SPLITS)}, got {split!r}")
    try:
        dist = importlib.metadata.distribution("molsets")
    except importlib.metadata.PackageNotFoundError as exc:
        raise ImportError("the molecule data need the molsets wheel: "
                          "pip install --no-deps molsets==0.3.1") from exc
    path = Path(str(dist.locate_file(f"moses/dataset/data/{split}.csv.gz")))
    if not path.is_file():
        raise ImportError(f"molsets is installed but has no {path.name}; reinstall it: "
                          "pip install --no-deps --force-reinstall molsets==0.3.1")
    return path


def iter_smiles(split: str = "train") -> Iterator[str]:
    """The SMILES of a MOSES split, in file order."""
    with gzip.open(moses_csv(split), "rt") as fh:
        header = fh.readline().strip().split(",")
        col = header.index("SMILES")
        for line in fh:
            if line.strip():
                yield line.rstrip("\n").split(",")[col]


def load_smiles(n: int | None = None, split: str = "train", seed: int | None = None) -> list[str]:
    """``n`` SMILES of a split (all with ``n=None``): the first n, or with ``seed`` a uniform
    random subset (in file order)."""
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise ValueError(f"n: expected a positive integer or None, got {n!r}")
    if seed is None:
        out: list[str] = []
        for s in iter_smiles(split):
            if n is not None and len(out) >= n:
                break
            out.append(s)
        return out
    every = list(iter_smiles(split))
    if n is None or n >= len(every):
        return every
    keep = np.sort(np.random.default_rng(seed).choice(len(every), size=n, replace=False))
    return [every[i] for i in keep]


def selfies_tokens(smiles: str) -> list[str] | None:
    """The SELFIES symbols of a SMILES string, or None when SELFIES cannot encode it."""
    import selfies as sf

    try:
        enc = sf.encoder(smiles)
    except sf.EncoderError:
        return None
    return list(sf.split_selfies(enc)) if enc else None


class Vocabulary:
    """Token ids of SELFIES symbols: the specials, then the symbols in sorted order.

    Args:
        symbols: The SELFIES symbols (each like ``"[C]"``); duplicates and specials are dropped.
        max_len: Symbols per molecule at most (the encoded length is max_len + 1, for EOS).
    """

    def __init__(self, symbols: Sequence[str], max_len: int) -> None:
        if max_len < 1:
            raise ValueError(f"max_len: expected an integer >= 1, got {max_len!r}")
        self.symbols: list[str] = list(SPECIALS) + sorted(set(symbols) - set(SPECIALS))
        self.index = {s: i for i, s in enumerate(self.symbols)}
        self.max_len = int(max_len)

    def __len__(self) -> int:
        return len(self.symbols)

    @classmethod
    def from_tokens(cls, token_lists: Sequence[Sequence[str]], max_len: int) -> Vocabulary:
        """The vocabulary of every symbol in ``token_lists``."""
        return cls(sorted({t for toks in token_lists for t in toks}), max_len)

    def encode(self, token_lists: Sequence[Sequence[str]]) -> NDArray[np.int64]:
        """(n, max_len + 1) ids: the symbols, EOS, then padding.

        Raises:
            ValueError: for a sequence longer than max_len or an unknown symbol.
        """
        out = np.zeros((len(token_lists), self.max_len + 1), np.int64)
        for i, toks in enumerate(token_lists):
            if len(toks) > self.max_len:
                raise ValueError(f"molecule {i}: {len(toks)} symbols, more than max_len {self.max_len}")
            try:
                out[i, : len(toks)] = [self.index[t] for t in toks]
            except KeyError as exc:
                raise ValueError(f"molecule {i}: symbol {exc.args[0]!r} is not in the vocabulary") from None
            out[i, len(toks)] = self.index[EOS]
        return out

    def selfies(self, ids: NDArray[np.integer]) -> list[str]:
        """SELFIES strings of rows of ids, each up to its first EOS or PAD (BOS is skipped)."""
        out = []
        for row in np.atleast_2d(ids):
            parts = []
            for i in row:
                if i in (0, 2):  # PAD, EOS
                    break
                if i != 1:
                    parts.append(self.symbols[int(i)])
            out.append("".join(parts))
        return out

    def smiles(self, ids: NDArray[np.integer]) -> list[str]:
        """SMILES of rows of ids (SELFIES decoding; "" for an empty molecule)."""
        return decode_selfies(self.selfies(ids))


def decode_selfies(strings: Sequence[str]) -> list[str]:
    """SMILES of SELFIES strings; "" for an empty molecule or one SELFIES cannot decode."""
    import selfies as sf

    out = []
    for s in strings:
        try:
            out.append((sf.decoder(s) or "") if s else "")
        except sf.DecoderError:
            out.append("")
    return out
