"""Latent maps s(.) by name: what the partition tree clusters and separates.

A configuration names its latent with a plain string (so it survives a checkpoint). The
built-in names are listed here explicitly, each with the module that builds it; a module is
imported only when its latent is first made, so no name depends on what was imported before.
Third-party maps are added with :func:`register_latent`.

Built-ins: ``x``/``identity`` (LaMCTS, "-nolatent"), ``features`` (the objective's features as
told), ``pca``/``pca-features``, ``cnn`` (the paper's random 3-D CNN over rollout frames,
appendix H.1; :mod:`lap3.latents.nav_cnn`), ``cnn-authors`` and ``nav-cnn-authors:TASK:SEED``
(the authors' exact CNN variant), ``positions`` (told rollout positions, as they are).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from lap3._lazy import resolve
from lap3.latents.base import FeatureLatent, IdentityLatent, LatentMap, PCALatent

LatentFactory = Callable[..., LatentMap]


def _identity(**kw: Any) -> LatentMap:
    return IdentityLatent()


def _features(**kw: Any) -> LatentMap:
    return FeatureLatent()


def _pca(latent_dim: int | None = None, **kw: Any) -> LatentMap:
    return PCALatent(latent_dim or 8, "x")


def _pca_features(latent_dim: int | None = None, **kw: Any) -> LatentMap:
    return PCALatent(latent_dim or 8, "features")


def _lazy(target: str, *fixed: Any) -> LatentFactory:
    """A factory that imports ``module:attr`` when first called."""
    def make(*args: Any, **kw: Any) -> LatentMap:
        factory = resolve(target)
        kw.pop("latent_dim", None)
        return factory(*fixed, *args, **kw)

    return make


_LATENTS: dict[str, LatentFactory] = {
    "x": _identity,
    "identity": _identity,
    "features": _features,
    "positions": _features,
    "pca": _pca,
    "pca-features": _pca_features,
    "cnn": _lazy("lap3.latents.nav_cnn:CNNLatent"),
    "cnn-authors": _lazy("lap3.latents.nav_cnn_authors:AuthorsCNNLatent"),
    "nav-cnn-authors": _lazy("lap3.latents.nav_cnn_authors:nav_authors_latent"),
}


def register_latent(name: str, factory: LatentFactory) -> None:
    """Make a latent map available to optimiser configs by ``name``."""
    if not name or ":" in name:
        raise ValueError(f"register_latent: name must be non-empty without ':', got {name!r}")
    _LATENTS[name] = factory


def available_latents() -> list[str]:
    """Registered latent map names (plus ``"auto"``)."""
    return ["auto", *sorted(_LATENTS)]


def is_latent_name(name: str) -> bool:
    """Whether ``name`` is ``"auto"``, a registered name, or ``"registered:arg:..."``.

    The ``name:arg`` form passes string arguments to the factory (e.g. the navigation latent
    ``"nav-cnn-authors:MazeS3:0"`` needs the task and seed to re-render frames), so that a
    configuration stays a plain string, serialisable in checkpoints.
    """
    return isinstance(name, str) and (name == "auto" or name.split(":", 1)[0] in _LATENTS)


def make_latent(name: str, has_features: bool, **kwargs: Any) -> LatentMap:
    """Build a latent map; ``"auto"`` means the features when told, else x itself.

    ``"base:a:b"`` calls the factory registered as ``base`` with positional arguments
    ``("a", "b")`` (see :func:`is_latent_name`).
    """
    if name == "auto":
        name = "features" if has_features else "x"
    base, *args = name.split(":")
    if base not in _LATENTS:
        raise ValueError(f"latent: unknown latent map {name!r}; choose from {', '.join(available_latents())}")
    return _LATENTS[base](*args, **kwargs)


__all__ = [
    "FeatureLatent",
    "IdentityLatent",
    "LatentFactory",
    "LatentMap",
    "PCALatent",
    "available_latents",
    "is_latent_name",
    "make_latent",
    "register_latent",
]
