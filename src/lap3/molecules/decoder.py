"""The molecule VAE's decoder in NumPy: latents (n, 32) to molecules, batched, greedy and
deterministic, without torch (appendix H.3; docs/tasks.md §11).

The weights and the SELFIES vocabulary ship with lap3 (``lap3/molecules/weights/``): a ``.npz``
of float32 arrays and a JSON card with the model sizes, the training configuration and the
measured validity, uniqueness, reconstruction and novelty. The GRU step is PyTorch's
(``torch.nn.GRU``, gates r, z, n), computed in float64.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lap3.molecules.data import Vocabulary

WEIGHTS = "selfies_vae"
"""The shipped model's file stem (``.npz`` weights, ``.json`` card)."""
_KEYS = ("embed.weight", "init_h.weight", "init_h.bias", "dec.weight_ih_l0", "dec.weight_hh_l0",
         "dec.bias_ih_l0", "dec.bias_hh_l0", "out.weight", "out.bias")


def _sigmoid(x: NDArray[np.float64]) -> NDArray[np.float64]:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # no overflow warning for large |x|


@dataclass
class Decoder:
    """Greedy batched decoding of latents (see the module docstring).

    Attributes:
        weights: The decoder's arrays, by their torch names.
        vocab: The SELFIES vocabulary.
        card: The model card (sizes, training configuration, metrics).
    """

    weights: dict[str, NDArray[np.float64]]
    vocab: Vocabulary
    card: dict[str, Any]

    @classmethod
    def load(cls, path: str | Path | None = None) -> Decoder:
        """The shipped model (``path=None``) or one written by ``python -m lap3.molecules.train``
        (the ``.npz`` path; its ``.json`` card beside it).

        Raises:
            FileNotFoundError: naming the missing file.
            ValueError: when the weights do not match the card.
        """
        if path is None:
            base = resources.files("lap3.molecules") / "weights"
            npz, card_file = base / f"{WEIGHTS}.npz", base / f"{WEIGHTS}.json"
        else:
            npz = Path(path)
            card_file = npz.with_suffix(".json")
        if not npz.is_file() or not card_file.is_file():
            raise FileNotFoundError(f"molecule model: {npz} or its card {card_file} is missing")
        card = json.loads(card_file.read_text())
        with npz.open("rb") as fh, np.load(fh) as z:
            missing = [k for k in _KEYS if k not in z.files]
            if missing:
                raise ValueError(f"molecule model {npz}: arrays {missing} are missing")
            weights = {k: np.asarray(z[k], np.float64) for k in _KEYS}
        vocab = Vocabulary(card["symbols"][3:], int(card["model"]["max_len"]))
        if vocab.symbols != card["symbols"] or weights["out.weight"].shape[0] != len(vocab):
            raise ValueError(f"molecule model {npz}: the card's vocabulary does not match the weights")
        return cls(weights, vocab, card)

    @property
    def latent_dim(self) -> int:
        return int(self.weights["init_h.weight"].shape[1])

    def ids(self, z: NDArray[np.floating]) -> NDArray[np.int64]:
        """Token ids (n, max_len + 1) of latents z (n, latent_dim), zero after the first EOS."""
        z = np.atleast_2d(np.asarray(z, np.float64))
        if z.ndim != 2 or z.shape[1] != self.latent_dim:
            raise ValueError(f"z: expected shape (n, {self.latent_dim}), got {np.shape(z)}")
        if not np.all(np.isfinite(z)):
            raise ValueError("z: latents must be finite")
        w = self.weights
        E, Wih, Whh = w["embed.weight"], w["dec.weight_ih_l0"], w["dec.weight_hh_l0"]
        bih, bhh = w["dec.bias_ih_l0"], w["dec.bias_hh_l0"]
        H = Whh.shape[1]
        n, T = z.shape[0], self.vocab.max_len + 1
        h = np.tanh(z @ w["init_h.weight"].T + w["init_h.bias"])
        z_part = z @ Wih[:, E.shape[1]:].T + bih  # the latent's share of the input gates, fixed
        W_tok = E @ Wih[:, : E.shape[1]].T  # (V, 3H): each token's share, precomputed
        tok = np.ones(n, np.int64)  # BOS
        out = np.zeros((n, T), np.int64)
        done = np.zeros(n, bool)
        for t in range(T):
            gi = W_tok[tok] + z_part
            gh = h @ Whh.T + bhh
            r = _sigmoid(gi[:, :H] + gh[:, :H])
            u = _sigmoid(gi[:, H:2 * H] + gh[:, H:2 * H])
            c = np.tanh(gi[:, 2 * H:] + r * gh[:, 2 * H:])
            h = (1.0 - u) * c + u * h
            tok = np.argmax(h @ w["out.weight"].T + w["out.bias"], axis=1)
            tok[done] = 0
            out[:, t] = tok
            done |= tok == 2
            if done.all():
                break
        return out

    def smiles(self, z: NDArray[np.floating]) -> list[str]:
        """SMILES of latents z (n, latent_dim); "" for an empty molecule."""
        return self.vocab.smiles(self.ids(z))
