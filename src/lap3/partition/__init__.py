"""The learned space partition: Algorithm 2 (:mod:`~lap3.partition.split`), the tree
(:mod:`~lap3.partition.tree`), UCB selection (:mod:`~lap3.partition.ucb`), the regret maths
(:mod:`~lap3.partition.regret`) and a read-only view (:mod:`~lap3.partition.view`)."""

from lap3.partition.split import SplitConfig, SplitResult, split_node, two_means
from lap3.partition.tree import Node, PartitionTree
from lap3.partition.ucb import select_leaf, ucb_scores
from lap3.partition.view import PartitionView

__all__ = [
    "Node",
    "PartitionTree",
    "PartitionView",
    "SplitConfig",
    "SplitResult",
    "select_leaf",
    "split_node",
    "two_means",
    "ucb_scores",
]
