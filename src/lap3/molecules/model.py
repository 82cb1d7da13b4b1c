"""The SELFIES GRU VAE in torch, for training (``python -m lap3.molecules.train``).

A sequence VAE over SELFIES tokens (Gómez-Bombarelli et al., ACS Cent. Sci. 2018, with SELFIES
for validity): a bidirectional GRU encoder gives the mean and log-variance of a 32-d Gaussian
posterior (the paper's latent size, appendix H.3); the decoder is a GRU whose initial state is
``tanh(W z + b)`` and whose input at each step is the previous token's embedding beside z. The
prior is N(0, I). Searching and decoding use :mod:`lap3.molecules.decoder`, a NumPy copy of the
decoder that needs no torch; the weights move between the two as plain arrays (``.npz``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import nn


@dataclass(frozen=True)
class VAEConfig:
    """Sizes of the model."""

    vocab: int
    max_len: int
    latent: int = 32
    embed: int = 48
    enc_hidden: int = 256
    dec_hidden: int = 384

    def to_dict(self) -> dict[str, int]:
        return asdict(self)


class SelfiesVAE(nn.Module):
    """Encoder, reparameterisation and teacher-forced decoder (see the module docstring)."""

    def __init__(self, cfg: VAEConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.embed = nn.Embedding(cfg.vocab, cfg.embed, padding_idx=0)
        self.enc = nn.GRU(cfg.embed, cfg.enc_hidden, batch_first=True, bidirectional=True)
        self.mu = nn.Linear(2 * cfg.enc_hidden, cfg.latent)
        self.logvar = nn.Linear(2 * cfg.enc_hidden, cfg.latent)
        self.init_h = nn.Linear(cfg.latent, cfg.dec_hidden)
        self.dec = nn.GRU(cfg.embed + cfg.latent, cfg.dec_hidden, batch_first=True)
        self.out = nn.Linear(cfg.dec_hidden, cfg.vocab)

    def encode(self, ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mu, logvar) of token ids (B, T) (EOS-terminated, zero-padded)."""
        lengths = (ids != 0).sum(dim=1).clamp(min=1).cpu()
        packed = nn.utils.rnn.pack_padded_sequence(self.embed(ids), lengths, batch_first=True,
                                                   enforce_sorted=False)
        _, h = self.enc(packed)  # (2, B, H)
        h = torch.cat([h[0], h[1]], dim=1)
        return self.mu(h), self.logvar(h)

    def decode_logits(self, z: torch.Tensor, ids: torch.Tensor, word_dropout: float = 0.0
                      ) -> torch.Tensor:
        """Teacher-forced logits (B, T, V): step t sees the token before it (BOS at t = 0).
        ``word_dropout``: the share of those previous tokens (BOS apart) replaced by padding,
        whose embedding is zero, so that the decoder must lean on z (Bowman et al., 2016)."""
        bos = torch.full((ids.shape[0], 1), 1, dtype=ids.dtype, device=ids.device)
        prev = torch.cat([bos, ids[:, :-1]], dim=1)
        if word_dropout > 0:
            drop = torch.rand(prev.shape) < word_dropout
            drop[:, 0] = False
            prev = prev.masked_fill(drop, 0)
        x = torch.cat([self.embed(prev), z[:, None, :].expand(-1, ids.shape[1], -1)], dim=2)
        h0 = torch.tanh(self.init_h(z))[None]
        y, _ = self.dec(x, h0)
        return self.out(y)

    def loss(self, ids: torch.Tensor, beta: float, word_dropout: float = 0.0
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(total, reconstruction, KL), each averaged over the batch; padding after EOS is not
        scored."""
        mu, logvar = self.encode(ids)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        logits = self.decode_logits(z, ids, word_dropout)
        # score every position up to and including EOS (the first pad after it is not a token)
        mask = torch.cumsum((ids == 2).long(), dim=1) - (ids == 2).long() == 0
        ce = nn.functional.cross_entropy(logits.transpose(1, 2), ids, reduction="none")
        rec = (ce * mask).sum(dim=1).mean()
        kl = (-0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).sum(dim=1)).mean()
        return rec + beta * kl, rec, kl

    @torch.no_grad()
    def greedy(self, z: torch.Tensor) -> torch.Tensor:
        """Greedy decoding of latents (B, latent) to ids (B, max_len + 1)."""
        n, T = z.shape[0], self.cfg.max_len + 1
        h = torch.tanh(self.init_h(z))[None]
        tok = torch.full((n,), 1, dtype=torch.long)
        out = torch.zeros((n, T), dtype=torch.long)
        done = torch.zeros(n, dtype=torch.bool)
        for t in range(T):
            x = torch.cat([self.embed(tok), z], dim=1)[:, None, :]
            y, h = self.dec(x, h)
            tok = self.out(y[:, 0]).argmax(dim=1)
            tok = torch.where(done, torch.zeros_like(tok), tok)
            out[:, t] = tok
            done |= tok == 2
            if bool(done.all()):
                break
        return out

    def arrays(self) -> dict[str, np.ndarray[Any, Any]]:
        """The decoder's weights as float32 arrays (the ``.npz`` that ships)."""
        sd = self.state_dict()
        keys = ("embed.weight", "init_h.weight", "init_h.bias", "dec.weight_ih_l0", "dec.weight_hh_l0",
                "dec.bias_ih_l0", "dec.bias_hh_l0", "out.weight", "out.bias")
        return {k: sd[k].detach().cpu().numpy().astype(np.float32) for k in keys}
