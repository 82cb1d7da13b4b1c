"""The molecule data, the SELFIES vocabulary, the VAE's training and its NumPy decoder."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from rdkit import Chem

from lap3.molecules.data import Vocabulary, load_smiles, moses_csv, selfies_tokens
from lap3.molecules.decoder import Decoder
from lap3.molecules.train import TrainConfig, save, train

SMALL = {"embed": 16, "enc_hidden": 32, "dec_hidden": 48, "batch": 32, "threads": 1}


def canon(s: str) -> str:
    return Chem.MolToSmiles(Chem.MolFromSmiles(s))


def test_the_loader_reads_the_shipped_moses_csv() -> None:
    assert moses_csv("train").name == "train.csv.gz"
    first = load_smiles(3)
    assert first[0] == "CCCS(=O)c1ccc2[nH]c(=NC(=O)OC)[nH]c2c1"  # the file's first row
    assert all(Chem.MolFromSmiles(s) is not None for s in first + load_smiles(5, split="test"))
    with pytest.raises(ValueError, match="split"):
        moses_csv("valid")
    with pytest.raises(ValueError, match="n:"):
        load_smiles(0)


def test_vocabulary_round_trips_molecules_and_names_bad_input() -> None:
    smiles = load_smiles(40)
    toks = [selfies_tokens(s) for s in smiles]
    assert all(t is not None for t in toks)
    vocab = Vocabulary.from_tokens(toks, max_len=72)  # type: ignore[arg-type]
    assert vocab.symbols[:3] == ["<pad>", "<bos>", "<eos>"]
    ids = vocab.encode(toks)  # type: ignore[arg-type]
    assert ids.shape == (40, 73)
    assert all(ids[i, len(t)] == 2 and not ids[i, len(t) + 1:].any() for i, t in enumerate(toks))  # type: ignore[arg-type]
    assert [canon(s) for s in vocab.smiles(ids)] == [canon(s) for s in smiles]
    with pytest.raises(ValueError, match="max_len"):
        Vocabulary.from_tokens(toks, max_len=5).encode(toks)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="not in the vocabulary"):
        vocab.encode([["[C]", "[Xe]"]])


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[object, Path]:
    torch.manual_seed(0)
    smiles = load_smiles(300)
    cfg = TrainConfig(molecules=300, max_steps=60, **SMALL)  # type: ignore[arg-type]
    res = train(cfg, smiles)
    out = tmp_path_factory.mktemp("vae") / "m.npz"
    save(res, cfg, out, None)
    return res, out


def test_a_few_batches_lower_the_loss(tiny: tuple[object, Path]) -> None:
    res = tiny[0]
    losses = np.array(res.losses)  # type: ignore[attr-defined]
    assert len(losses) == 60
    assert losses[-10:].mean() < 0.8 * losses[:5].mean()


def test_word_dropout_hides_the_decoders_previous_tokens(tiny: tuple[object, Path]) -> None:
    """Dropped input tokens become padding (zero embedding); BOS is always kept."""
    model = tiny[0].model  # type: ignore[attr-defined]
    ids = torch.tensor([[5, 6, 7, 2, 0], [8, 2, 0, 0, 0]])
    z = torch.randn(2, model.cfg.latent, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        plain = model.decode_logits(z, ids)
        torch.testing.assert_close(model.decode_logits(z, ids, 0.0), plain)
        all_dropped = model.decode_logits(z, ids, 1.0 - 1e-9)
        torch.testing.assert_close(all_dropped, model.decode_logits(z, torch.zeros_like(ids)))
        torch.testing.assert_close(all_dropped[:, 0], plain[:, 0])  # the BOS step is unchanged
        assert not torch.allclose(all_dropped[:, 1:], plain[:, 1:])


def test_numpy_decoder_matches_torch_and_is_deterministic(tiny: tuple[object, Path]) -> None:
    res, path = tiny
    dec = Decoder.load(path)
    assert dec.latent_dim == 32 and dec.vocab.symbols == res.vocab.symbols  # type: ignore[attr-defined]
    z = np.random.default_rng(1).standard_normal((64, 32))
    ids = dec.ids(z)
    want = res.model.greedy(torch.from_numpy(z).float()).numpy()  # type: ignore[attr-defined]
    np.testing.assert_array_equal(ids, want)
    assert dec.smiles(z) == dec.smiles(z.copy())
    # every decoded string is a molecule (SELFIES), possibly empty
    assert all(s == "" or Chem.MolFromSmiles(s) is not None for s in dec.smiles(z))
    with pytest.raises(ValueError, match="shape"):
        dec.ids(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="finite"):
        dec.ids(np.full((1, 32), np.nan))


def test_missing_weights_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="nothing.npz"):
        Decoder.load(tmp_path / "nothing.npz")


def test_latent_task_scores_the_decoded_molecules(tiny: tuple[object, Path]) -> None:
    from lap3.molecules.objectives import score
    from lap3.tasks.molecules import MoleculeObjective

    path = tiny[1]
    task = MoleculeObjective("qed", weights=str(path))
    assert task.space.dim == 32 and task.default_budget == 1000
    X = np.random.default_rng(2).standard_normal((8, 32))
    values, feats = task(X)
    np.testing.assert_allclose(values, score(Decoder.load(path).smiles(X), "qed"))
    assert feats is None and task.partition_latent == "x"
    with pytest.raises(FileNotFoundError, match="missing"):
        MoleculeObjective("qed", weights=str(path.with_name("other.npz")))


def test_the_shipped_model_loads_offline_and_decodes_diverse_molecules(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The weights in the package load and decode with no network (sockets refused), and its
    card's figures are those of the weights: validity and uniqueness re-measured on 500 prior
    samples agree with the card's (measured on 10,000) within sampling error."""
    import socket

    def no_network(*a: object, **k: object) -> None:
        raise OSError("network disabled in this test")

    monkeypatch.setattr(socket, "socket", no_network)
    monkeypatch.setattr(socket, "create_connection", no_network)
    dec = Decoder.load()
    card = dec.card
    assert dec.latent_dim == 32 and card["model"]["latent"] == 32
    m = card["metrics"]
    assert set(m) >= {"validity", "uniqueness", "novelty", "reconstruction"}
    z = np.random.default_rng(123).standard_normal((500, 32))
    smiles = dec.smiles(z)
    assert smiles == dec.smiles(z.copy())  # deterministic
    canon_ok = [Chem.MolToSmiles(mol) for s in smiles if s and (mol := Chem.MolFromSmiles(s))]
    validity, uniqueness = len(canon_ok) / 500, len(set(canon_ok)) / max(1, len(canon_ok))
    assert abs(validity - m["validity"]) < 0.05
    assert uniqueness >= m["uniqueness"] - 0.05  # fewer samples: at least as unique
    assert uniqueness > 0.5  # the latent carries information (no posterior collapse)
