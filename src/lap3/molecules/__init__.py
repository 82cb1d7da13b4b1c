"""Molecular design in a learned latent space (appendix H.3; tables 9, 15, 20): the MOSES data,
a SELFIES GRU VAE trained by lap3, and RDKit objectives (docs/tasks.md)."""
