"""Train the molecule VAE on MOSES and write the weights and the model card (docs/models.md).

    python -m lap3.molecules.train --molecules 250000 --minutes 50 --out lap3_out/selfies_vae.npz
    python -m lap3.molecules.train --ship          # the same, into the package (what lap3 ships)

Needs torch (``pip install 'lap3[molecules]'``). Tokenising runs in worker processes; training
uses the CPU threads torch is given (``--threads``). The card records the configuration, the
loss curve and four metrics of the trained decoder (NumPy, as searched): validity and uniqueness
of 10,000 molecules decoded from prior samples, novelty (unique valid ones not in the training
subset), and reconstruction (held-out MOSES test molecules encoded to their posterior mean and
decoded greedily, the share that come back as the same canonical SMILES).
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lap3.molecules.data import Vocabulary, load_smiles, selfies_tokens


@dataclass(frozen=True)
class TrainConfig:
    """Settings of one training run (stored in the card)."""

    molecules: int = 250_000
    max_len: int = 72
    batch: int = 256
    lr: float = 1e-3
    beta: float = 0.25
    anneal: float = 0.4
    word_dropout: float = 0.2
    minutes: float = 50.0
    max_steps: int | None = None
    seed: int = 0
    threads: int = 2
    eval_prior: int = 10_000
    eval_heldout: int = 2_000
    embed: int = 48
    enc_hidden: int = 192
    dec_hidden: int = 256


@dataclass
class TrainResult:
    """What a run produced: the model, its vocabulary and the loss curve."""

    model: Any
    vocab: Vocabulary
    losses: list[float] = field(default_factory=list)
    steps: int = 0
    seconds: float = 0.0
    kept: int = 0


def tokenise(smiles: list[str], workers: int = 2) -> list[list[str] | None]:
    """SELFIES symbols of each SMILES (None where SELFIES cannot encode it)."""
    if workers <= 1 or len(smiles) < 2000:
        return [selfies_tokens(s) for s in smiles]
    with ProcessPoolExecutor(workers) as pool:
        return list(pool.map(selfies_tokens, smiles, chunksize=2000))


def train(cfg: TrainConfig, smiles: list[str], progress: bool = False) -> TrainResult:
    """Tokenise, build the vocabulary and train for ``cfg.minutes`` or ``cfg.max_steps``."""
    import torch

    from lap3.molecules.model import SelfiesVAE, VAEConfig

    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    toks = [t for t in tokenise(smiles, cfg.threads) if t is not None and len(t) <= cfg.max_len]
    if len(toks) < 2:
        raise ValueError(f"molecules: {len(toks)} of {len(smiles)} encode within max_len {cfg.max_len}")
    vocab = Vocabulary.from_tokens(toks, cfg.max_len)
    data = torch.from_numpy(vocab.encode(toks))
    model = SelfiesVAE(VAEConfig(vocab=len(vocab), max_len=cfg.max_len, embed=cfg.embed,
                                 enc_hidden=cfg.enc_hidden, dec_hidden=cfg.dec_hidden))
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    gen = torch.Generator().manual_seed(cfg.seed)
    res = TrainResult(model, vocab, kept=len(toks))
    budget_s = 60.0 * cfg.minutes
    steps_est = cfg.max_steps or max(1, int(budget_s / 0.25))  # for the beta ramp, refined below
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=int(budget_s), unit="s", desc="training")
    t0 = time.perf_counter()
    step = 0
    while True:
        for batch in torch.randperm(len(data), generator=gen).split(cfg.batch):
            elapsed = time.perf_counter() - t0
            if (cfg.max_steps is not None and step >= cfg.max_steps) or \
                    (cfg.max_steps is None and elapsed >= budget_s):
                break
            if step == 20 and cfg.max_steps is None:  # measured speed: the ramp spans anneal x run
                steps_est = max(1, int(budget_s / (elapsed / step)))
            beta = cfg.beta * min(1.0, step / max(1.0, cfg.anneal * steps_est))
            ids = data[batch]
            ids = ids[:, : int((ids != 0).sum(dim=1).max())]  # trim the batch's common padding
            loss, rec, kl = model.loss(ids, beta, cfg.word_dropout)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            res.losses.append(float((rec + kl).detach()))
            step += 1
            if bar is not None and step % 20 == 0:
                bar.n = min(int(elapsed), int(budget_s))
                bar.set_postfix(rec=f"{float(rec.detach()):.2f}", kl=f"{float(kl.detach()):.1f}",
                                beta=f"{beta:.2f}")
                bar.refresh()
        else:
            continue
        break
    if bar is not None:
        bar.close()
    res.steps, res.seconds = step, time.perf_counter() - t0
    return res


def canonical(smiles: str) -> str | None:
    """Canonical SMILES, or None for an invalid or empty molecule (RDKit's messages silenced)."""
    from lap3.molecules.objectives import canonical as canon

    return (canon(smiles) or None) if smiles else None


def evaluate(res: TrainResult, decoder: Any, train_smiles: list[str], heldout: list[str],
             n_prior: int, seed: int) -> dict[str, float]:
    """The card's metrics of a trained model (see the module docstring)."""
    import torch

    z = np.random.default_rng(seed).standard_normal((n_prior, decoder.latent_dim))
    valid = [c for c in map(canonical, decoder.smiles(z)) if c is not None]
    unique = set(valid)
    known = {c for c in map(canonical, train_smiles) if c is not None}
    pairs = [(s, t) for s, t in zip(heldout, tokenise(heldout, 1), strict=True)
             if t is not None and len(t) <= res.vocab.max_len and all(x in res.vocab.index for x in t)]
    with torch.no_grad():
        mu, _ = res.model.encode(torch.from_numpy(res.vocab.encode([t for _, t in pairs])))
    back = decoder.smiles(mu.numpy().astype(np.float64))
    same = [canonical(s) == canonical(b) for (s, _), b in zip(pairs, back, strict=True)]
    return {"validity": len(valid) / n_prior, "uniqueness": len(unique) / max(1, len(valid)),
            "novelty": len(unique - known) / max(1, len(unique)),
            "reconstruction": float(np.mean(same)) if same else 0.0,
            "heldout_encodable": len(pairs) / max(1, len(heldout))}


def save(res: TrainResult, cfg: TrainConfig, out: Path, metrics: dict[str, float] | None) -> None:
    """Write ``out`` (.npz weights) and its ``.json`` card."""
    out.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, NDArray[np.float32]] = res.model.arrays()
    np.savez_compressed(out, **arrays)  # type: ignore[arg-type]
    card = {"model": res.model.cfg.to_dict(), "symbols": res.vocab.symbols, "train": asdict(cfg),
            "steps": res.steps, "seconds": round(res.seconds, 1), "molecules_kept": res.kept,
            "loss_first": res.losses[0] if res.losses else None,
            "loss_last_100": float(np.mean(res.losses[-100:])) if res.losses else None,
            "metrics": metrics, "data": "MOSES train split (molsets 0.3.1 wheel)"}
    out.with_suffix(".json").write_text(json.dumps(card, indent=1) + "\n")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m lap3.molecules.train", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    d = TrainConfig()
    ap.add_argument("--molecules", type=int, default=d.molecules, help="training subset size")
    ap.add_argument("--minutes", type=float, default=d.minutes, help="training time (tokenising apart)")
    ap.add_argument("--max-steps", type=int, default=None, help="stop after this many batches")
    ap.add_argument("--batch", type=int, default=d.batch)
    ap.add_argument("--lr", type=float, default=d.lr)
    ap.add_argument("--beta", type=float, default=d.beta, help="final KL weight")
    ap.add_argument("--word-dropout", type=float, default=d.word_dropout,
                    help="share of the decoder's input tokens dropped in training")
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--dec-hidden", type=int, default=d.dec_hidden, help="decoder GRU width")
    ap.add_argument("--enc-hidden", type=int, default=d.enc_hidden, help="encoder GRU width")
    ap.add_argument("--threads", type=int, default=d.threads)
    ap.add_argument("--out", default="lap3_out/selfies_vae.npz")
    ap.add_argument("--ship", action="store_true", help="write into the package (lap3/molecules/weights)")
    a = ap.parse_args(argv)
    for name in ("molecules", "batch", "threads", "dec_hidden", "enc_hidden"):
        if getattr(a, name) < 1:
            ap.error(f"--{name.replace('_', '-')}: expected a positive integer, got {getattr(a, name)}")
    if a.minutes <= 0 or a.lr <= 0 or a.beta < 0 or not 0 <= a.word_dropout < 1:
        ap.error("--minutes and --lr must be > 0, --beta >= 0, --word-dropout in [0, 1)")
    cfg = TrainConfig(molecules=a.molecules, batch=a.batch, lr=a.lr, beta=a.beta, minutes=a.minutes,
                      max_steps=a.max_steps, seed=a.seed, threads=a.threads,
                      word_dropout=a.word_dropout, dec_hidden=a.dec_hidden,
                      enc_hidden=a.enc_hidden)
    out = Path(__file__).parent / "weights" / "selfies_vae.npz" if a.ship else Path(a.out)
    from lap3.molecules.decoder import Decoder

    smiles = load_smiles(cfg.molecules, "train", seed=cfg.seed)
    res = train(cfg, smiles, progress=True)
    save(res, cfg, out, None)
    metrics = evaluate(res, Decoder.load(out), smiles, load_smiles(cfg.eval_heldout, "test"),
                       cfg.eval_prior, cfg.seed)
    save(res, cfg, out, metrics)
    print(json.dumps({"out": str(out), "steps": res.steps, "minutes": round(res.seconds / 60, 1),
                      **metrics}, indent=1))


if __name__ == "__main__":
    main()
