"""The action space of the compiler task (appendix H.2): AutoPhase's 46 passes, in LLVM 19 syntax.

The list and its order are AutoPhase's (Haj-Ali et al., "AutoPhase: Juggling HLS Phase Orderings
in Random Forests with Deep Reinforcement Learning", MLSys 2020; the ``opt_passes_str`` of
``gym-hls/gym_hls/envs/getcycle.py`` in github.com/ucb-bar/autophase), which the LaP³ paper
follows: 46 entries, of which ``-functionattrs`` appears twice (actions 19 and 40) and
``-terminate`` is AutoPhase's "stop" action, a no-op in a fixed-length trajectory.

AutoPhase ran LLVM 3.x's legacy pass manager. Each pass is written here as an element of an
LLVM 19 ``opt -passes=`` pipeline at its pass-manager level (``function(...)``,
``function(loop(...))``, ``cgscc(...)``, module passes bare). Four passes no longer exist and get
their closest LLVM 19 equivalent (the ``note`` of each):

* ``-scalarrepl`` and ``-scalarrepl-ssa`` (removed in LLVM 3.9, replaced by SROA): ``sroa`` with
  ``preserve-cfg`` and ``modify-cfg``;
* ``-loop-unswitch`` (removed in LLVM 15): ``simple-loop-unswitch<nontrivial>``, which also
  unswitches non-trivial conditions as the old pass did;
* ``-prune-eh`` (removed in LLVM 16; it inferred ``nounwind`` and deleted dead exception edges):
  ``function-attrs`` followed by ``simplifycfg``, the passes that took over its work.

``instcombine`` runs as ``instcombine<no-verify-fixpoint>`` (a long sequence can leave it short
of a fixpoint, which LLVM 19 would otherwise report as an error), and ``codegenprepare`` needs
the profile summary analysis to run inside ``opt`` (``require<profile-summary>``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Pass:
    """One action: AutoPhase's flag and the LLVM 19 pipeline text that runs it."""

    flag: str
    pipeline: str
    note: str = ""


PASSES: tuple[Pass, ...] = (
    Pass("-correlated-propagation", "function(correlated-propagation)"),
    Pass("-scalarrepl", "function(sroa<preserve-cfg>)", "removed in LLVM 3.9: SROA"),
    Pass("-lowerinvoke", "function(lower-invoke)"),
    Pass("-strip", "strip"),
    Pass("-strip-nondebug", "strip-nondebug"),
    Pass("-sccp", "function(sccp)"),
    Pass("-globalopt", "globalopt"),
    Pass("-gvn", "function(gvn)"),
    Pass("-jump-threading", "function(jump-threading)"),
    Pass("-globaldce", "globaldce"),
    Pass("-loop-unswitch", "function(loop-mssa(simple-loop-unswitch<nontrivial>))",
         "removed in LLVM 15: simple-loop-unswitch"),
    Pass("-scalarrepl-ssa", "function(sroa<modify-cfg>)", "removed in LLVM 3.9: SROA"),
    Pass("-loop-reduce", "function(loop(loop-reduce))"),
    Pass("-break-crit-edges", "function(break-crit-edges)"),
    Pass("-loop-deletion", "function(loop(loop-deletion))"),
    Pass("-reassociate", "function(reassociate)"),
    Pass("-lcssa", "function(lcssa)"),
    Pass("-codegenprepare", "require<profile-summary>,function(codegenprepare)"),
    Pass("-memcpyopt", "function(memcpyopt)"),
    Pass("-functionattrs", "cgscc(function-attrs)"),
    Pass("-loop-idiom", "function(loop(loop-idiom))"),
    Pass("-lowerswitch", "function(lower-switch)"),
    Pass("-constmerge", "constmerge"),
    Pass("-loop-rotate", "function(loop(loop-rotate))"),
    Pass("-partial-inliner", "partial-inliner"),
    Pass("-inline", "cgscc(inline)"),
    Pass("-early-cse", "function(early-cse)"),
    Pass("-indvars", "function(loop(indvars))"),
    Pass("-adce", "function(adce)"),
    Pass("-loop-simplify", "function(loop-simplify)"),
    Pass("-instcombine", "function(instcombine<no-verify-fixpoint>)"),
    Pass("-simplifycfg", "function(simplifycfg)"),
    Pass("-dse", "function(dse)"),
    Pass("-loop-unroll", "function(loop-unroll)"),
    Pass("-lower-expect", "function(lower-expect)"),
    Pass("-tailcallelim", "function(tailcallelim)"),
    Pass("-licm", "function(loop-mssa(licm))"),
    Pass("-sink", "function(sink)"),
    Pass("-mem2reg", "function(mem2reg)"),
    Pass("-prune-eh", "cgscc(function-attrs),function(simplifycfg)",
         "removed in LLVM 16: function-attrs then simplifycfg"),
    Pass("-functionattrs", "cgscc(function-attrs)", "AutoPhase lists it twice"),
    Pass("-ipsccp", "ipsccp"),
    Pass("-deadargelim", "deadargelim"),
    Pass("-sroa", "function(sroa)"),
    Pass("-loweratomic", "function(lower-atomic)"),
    Pass("-terminate", "", "AutoPhase's stop action: a no-op here"),
)
"""The 46 actions, in AutoPhase's order."""

N_PASSES = len(PASSES)
TRAJECTORY_LENGTH = 45
"""Passes per trajectory (appendix H.2)."""
O3_PIPELINE = "default<O3>"
"""The -O3 baseline: LLVM's own O3 pipeline on the same IR."""
VECTORISERS = ("loop-vectorize", "slp-vectorizer", "vector-combine", "load-store-vectorizer")
"""-O3's vectorising passes, none of which is among the 46 actions."""


def without_passes(printed: str, names: Sequence[str] = VECTORISERS) -> str:
    """A pipeline printed by ``opt -print-pipeline-passes`` without the named passes (with or
    without ``<params>``) and without the writer pass that printing appends: -O3 minus its
    vectorisers, the nearest software analogue of the paper's HLS target, which does not
    vectorise (docs/tasks.md §10).

    Raises:
        ValueError: when the text is not a printed pipeline (unbalanced parentheses).
    """
    if printed.count("(") != printed.count(")"):
        raise ValueError(f"not a printed opt pipeline: unbalanced parentheses in {printed[:80]!r}")
    drop = set(names) | {"BitcodeWriterPass", "PrintModulePass"}
    out: list[str] = []  # characters of the result, element by element
    i, n = 0, len(printed)
    while i < n:
        j = i  # one element: a name, its <params>, up to the next ',', '(' or ')' at depth 0
        depth = 0
        while j < n and (depth > 0 or printed[j] not in ",()"):
            depth += {"<": 1, ">": -1}.get(printed[j], 0)
            j += 1
        name = printed[i:j].strip()
        base = name.split("<", 1)[0]
        sep = printed[j] if j < n else ""
        if base in drop and sep != "(":
            if out and out[-1] == "," and sep != ",":
                out.pop()  # "a,x)" -> "a)"
            i = j + 1 if sep == "," else j
            continue
        out.append(name)
        if sep:
            out.append(sep)
        i = j + 1
    text = "".join(out)
    return text[:-1] if text.endswith(",") else text


def pipeline(actions: Sequence[int]) -> str:
    """The ``opt -passes=`` text of a sequence of action indices ("" when all are no-ops).

    Raises:
        ValueError: for an index outside 0 .. 45.
    """
    parts = []
    for a in actions:
        i = int(a)
        if not 0 <= i < N_PASSES:
            raise ValueError(f"pass sequence: action {a!r} is not in 0..{N_PASSES - 1}")
        if PASSES[i].pipeline:
            parts.append(PASSES[i].pipeline)
    return ",".join(parts)


def flags(actions: Sequence[int]) -> list[str]:
    """AutoPhase's flags of a sequence, e.g. ``["-mem2reg", "-gvn"]``."""
    return [PASSES[int(a)].flag for a in actions]


def parse_flags(text: str) -> list[int]:
    """Action indices of a whitespace-separated list of AutoPhase flags (the first match of a
    repeated flag); the inverse of :func:`flags` for a sequence written to a file.

    Raises:
        ValueError: naming an unknown flag.
    """
    index: dict[str, int] = {}
    for i, p in enumerate(PASSES):
        index.setdefault(p.flag, i)
    out = []
    for tok in text.split():
        name = tok if tok.startswith("-") else f"-{tok}"
        if name not in index:
            raise ValueError(f"pass sequence: unknown pass {tok!r}; known: {' '.join(index)}")
        out.append(index[name])
    return out
