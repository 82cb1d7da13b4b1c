"""Program features of textual LLVM IR (docs/tasks.md §10): LaP³'s partition latent on the compiler task.

AutoPhase (Haj-Ali et al., MLSys 2020) described a program by 56 counts of its IR: instructions
by opcode, basic blocks by size and by their phi nodes, and a few kinds (binary operations with
a constant operand, memory instructions, calls). :func:`ir_features` computes counts of the
same kind from the text that ``opt -S`` prints: one count per opcode of :data:`OPCODES` and the
structural counts of :data:`STRUCTURE`, :data:`N_FEATURES` in all. :func:`normalise` divides
them by the unoptimised program's instruction count, so that features of one program's
sequences are comparable and O(1).
"""

from __future__ import annotations

import re

import numpy as np

from lap3.space import FloatArray

OPCODES: tuple[str, ...] = (
    "ret", "br", "switch", "indirectbr", "invoke", "resume", "unreachable", "callbr",
    "fneg", "add", "fadd", "sub", "fsub", "mul", "fmul", "udiv", "sdiv", "fdiv", "urem", "srem",
    "frem", "shl", "lshr", "ashr", "and", "or", "xor", "extractelement", "insertelement",
    "shufflevector", "extractvalue", "insertvalue", "alloca", "load", "store", "fence",
    "cmpxchg", "atomicrmw", "getelementptr", "trunc", "zext", "sext", "fptrunc", "fpext",
    "fptoui", "fptosi", "uitofp", "sitofp", "ptrtoint", "inttoptr", "bitcast", "addrspacecast",
    "icmp", "fcmp", "phi", "select", "call", "va_arg", "landingpad", "freeze",
)
"""LLVM 19's instruction opcodes, in the order of their feature columns."""
STRUCTURE: tuple[str, ...] = (
    "instructions", "functions", "blocks", "blocks_lt15", "blocks_15_500", "blocks_no_phi",
    "blocks_phi_1_3", "phi_args", "binop_const", "memory", "globals", "calls_nonvoid",
)
"""Structural counts after the opcode counts (AutoPhase's kinds): all instructions, defined
functions, basic blocks, blocks with < 15 and with 15-500 instructions, blocks without phi nodes
and with 1-3, total phi arguments, binary operations with a constant operand, memory
instructions (load, store, alloca, getelementptr), global variables, calls whose result is used."""
N_FEATURES = len(OPCODES) + len(STRUCTURE)

_OPCODE = {name: i for i, name in enumerate(OPCODES)}
_BINOPS = frozenset({"add", "fadd", "sub", "fsub", "mul", "fmul", "udiv", "sdiv", "fdiv", "urem",
                     "srem", "frem", "shl", "lshr", "ashr", "and", "or", "xor"})
_MEMORY = frozenset({"load", "store", "alloca", "getelementptr"})
_CALL_PREFIX = ("tail ", "musttail ", "notail ")
_LABEL = re.compile(r"^[\w.$\"-]+:")
_CONST = re.compile(r"^(?:-?\d|<|true$|false$|poison$|undef$|null$|zeroinitializer$)")


def _opcode(line: str) -> tuple[str, str, bool]:
    """(opcode, the text after it, has a result) of an instruction line (stripped, no label)."""
    rest = line
    has_result = False
    if rest.startswith("%"):
        eq = rest.find(" = ")
        if eq > 0:
            rest = rest[eq + 3:]
            has_result = True
    for p in _CALL_PREFIX:
        if rest.startswith(p):
            rest = rest[len(p):]
            break
    op, _, after = rest.partition(" ")
    return op.rstrip(","), after, has_result


def _has_const_operand(operands: str) -> bool:
    """Whether either operand of ``<flags> <type> a, b`` is a literal constant."""
    first, _, second = operands.partition(",")
    words = first.split()
    a = words[-1] if words else ""
    b = second.split()[0] if second.split() else ""
    return bool(_CONST.match(a) or _CONST.match(b))


def ir_counts(ir: str) -> FloatArray:
    """Raw feature counts (N_FEATURES,) of a module's textual IR (see the module docstring)."""
    out = np.zeros(N_FEATURES)
    base = len(OPCODES)
    s = {name: base + i for i, name in enumerate(STRUCTURE)}
    in_fn = False
    block_n = block_phi = 0
    started = False

    def close_block() -> None:
        if not started or block_n == 0:  # a function's first label opens its entry block
            return
        out[s["blocks"]] += 1
        if block_n < 15:
            out[s["blocks_lt15"]] += 1
        elif block_n <= 500:
            out[s["blocks_15_500"]] += 1
        if block_phi == 0:
            out[s["blocks_no_phi"]] += 1
        elif block_phi <= 3:
            out[s["blocks_phi_1_3"]] += 1

    for raw in ir.splitlines():
        if not in_fn:
            if raw.startswith("define "):
                in_fn, started, block_n, block_phi = True, True, 0, 0
                out[s["functions"]] += 1
            elif raw.startswith("@") and " = " in raw and ("global " in raw or "constant " in raw):
                out[s["globals"]] += 1
            continue
        if raw.startswith("}"):
            close_block()
            in_fn = False
            continue
        line = raw.strip()
        if not line or line.startswith(";") or line.startswith("#"):
            continue
        if not raw[0].isspace() and _LABEL.match(line):
            close_block()
            started, block_n, block_phi = True, 0, 0
            continue
        op, after, has_result = _opcode(line)
        block_n += 1
        out[s["instructions"]] += 1
        j = _OPCODE.get(op)
        if j is not None:
            out[j] += 1
        if op == "phi":
            block_phi += 1
            out[s["phi_args"]] += line.count("[")
        elif op in _BINOPS:
            if _has_const_operand(after):
                out[s["binop_const"]] += 1
        elif op == "call" and has_result:
            out[s["calls_nonvoid"]] += 1
        if op in _MEMORY:
            out[s["memory"]] += 1
    return out


def instruction_count(ir: str) -> int:
    """Static instruction count of a module's defined functions."""
    return int(ir_counts(ir)[len(OPCODES)])


def normalise(counts: FloatArray, reference: float) -> FloatArray:
    """Counts divided by ``reference`` (the unoptimised program's instruction count)."""
    return np.asarray(counts, dtype=float) / max(float(reference), 1.0)
