"""The learned space partition: Algorithm 2 (split), the tree, and UCB selection."""

from lap3.partition.split import SplitConfig, SplitResult, split_node, two_means
from lap3.partition.tree import Node, PartitionTree
from lap3.partition.ucb import select_leaf, ucb_scores

__all__ = [
    "Node",
    "PartitionTree",
    "SplitConfig",
    "SplitResult",
    "select_leaf",
    "split_node",
    "two_means",
    "ucb_scores",
]
