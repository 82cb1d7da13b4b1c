"""Built-in optimisers; importing this package registers them."""

from lap3.optimizers.random_search import RandomSearch

__all__ = ["RandomSearch"]
