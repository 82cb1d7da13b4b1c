"""Compile, run and measure a program under a pass sequence (appendix H.2; docs/tasks.md §10).

One evaluation of a sequence on a program:

1. ``opt -passes=<sequence>`` on the program's IR, emitted once per program with
   ``clang -O1 -Xclang -disable-llvm-passes -emit-llvm`` (unoptimised, but with the inliner's
   hints, so that ``-inline`` has work);
2. the same back end for every sequence and both baselines: ``llc -O2`` to an object file and
   a static link (``clang -static``), so that only the IR passes differ;
3. ``valgrind --tool=callgrind --toggle-collect=main``: the instructions executed by ``main``
   and its callees, deterministic for a given binary. The paper counted HLS clock cycles with
   LegUp, which is not available here; executed instructions are the software analogue.

The program must print what it printed unoptimised and exit 0 (each program checks its own
result). A sequence that fails in ``opt``, fails to compile, crashes, times out or prints a
wrong result costs :data:`FAIL_FACTOR` times the unoptimised count, worse than any working
sequence, and its :attr:`Evaluation.reason` says why; it never raises.

Evaluations are cached by the content hash of (toolchain, program, back end, pipeline) in
memory and in a cache directory (one small JSON file each, written atomically), and runs by the
hash of the optimised IR, since many sequences produce the same program. ``-O0`` (no pass) and
``-O3`` (``default<O3>``) are evaluated the same way.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import tempfile
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from lap3.envs.compiler.features import ir_counts
from lap3.envs.compiler.passes import O3_PIPELINE, pipeline, without_passes
from lap3.envs.compiler.toolchain import Toolchain, find_toolchain
from lap3.space import FloatArray

PROGRAMS: tuple[str, ...] = ("adpcm", "aes", "blowfish", "dhrystone", "gsm", "matmul", "mpeg2",
                             "qsort", "sha")
"""The nine programs, named after the CHStone suite (Hara et al., 2008) that the paper used;
written for lap3, each on fixed inputs, printing a checksum and exiting 0 only when correct."""
HELD_OUT: tuple[str, ...] = ("crc32",)
"""Programs outside the table, on which settings (LaP3's Cp) are chosen."""
FRONTEND_FLAGS = ("-O1", "-Xclang", "-disable-llvm-passes", "-g0", "-emit-llvm", "-c")
BACKEND_FLAGS = ("-O2", "-filetype=obj", "-relocation-model=static")
FAIL_FACTOR = 2.0
"""A failing sequence costs this many times the unoptimised program's count."""
DEFAULT_TIMEOUT_S = 20.0
"""Per step (opt, llc, link, run) of one evaluation."""
CACHE_ENV = "LAP3_COMPILER_CACHE"
"""Environment variable naming the cache directory ("off" disables the disk cache)."""
_RUN_ENV = {"PATH": "/usr/bin:/bin", "LC_ALL": "C"}  # the same environment for every run
_COLLECTED = re.compile(r"Collected\s*:\s*(\d+)")


def program_source(name: str) -> str:
    """The C source of one of :data:`PROGRAMS`.

    Raises:
        ValueError: for an unknown program.
    """
    if name not in PROGRAMS + HELD_OUT:
        raise ValueError(f"program: unknown program {name!r}; choose from {', '.join(PROGRAMS + HELD_OUT)}")
    return (resources.files("lap3.envs.compiler") / "programs" / f"{name}.c").read_text()


def default_cache_dir() -> Path | None:
    """``$LAP3_COMPILER_CACHE``, else ``$XDG_CACHE_HOME/lap3/compiler`` (``~/.cache``); None
    when the variable is ``off``."""
    env = os.environ.get(CACHE_ENV)
    if env is not None:
        return None if env.lower() in ("off", "0", "none", "") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "lap3" / "compiler"


@dataclass
class Evaluation:
    """One sequence's result.

    Attributes:
        cost: Instructions executed by ``main`` (``FAIL_FACTOR`` x the -O0 count on failure).
        ir_instructions: Static instruction count of the optimised IR (0 when ``opt`` failed).
        counts: Raw IR feature counts (:func:`lap3.envs.compiler.features.ir_counts`).
        ok: Whether the program ran and printed the right result.
        reason: Why it failed ("" when ok).
        cached: Whether the result came from the cache (not stored).
    """

    cost: float
    ir_instructions: int
    counts: list[float]
    ok: bool
    reason: str = ""
    cached: bool = field(default=False, compare=False)


def _digest(*parts: str) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p.encode())
        h.update(b"\0")
    return h.hexdigest()


class CompilerEnv:
    """One program with its toolchain, work directory and caches.

    Args:
        program: One of :data:`PROGRAMS`, or any name with ``source``.
        source: A C program of the user's own (printing its result and exiting 0 when it is
            right, as the built-in ones do) instead of a built-in one.
        cache_dir: Where evaluations are cached (default :func:`default_cache_dir`; None: in
            memory only).
        timeout_s: Limit of each step of an evaluation.
        toolchain: Defaults to :func:`~lap3.envs.compiler.toolchain.find_toolchain` (which
            raises :class:`~lap3.envs.compiler.toolchain.ToolchainError` when a tool is missing).

    Raises:
        RuntimeError: when the unoptimised program does not build, run and exit 0.
    """

    def __init__(self, program: str, cache_dir: str | Path | None | bool = True,
                 timeout_s: float = DEFAULT_TIMEOUT_S, toolchain: Toolchain | None = None,
                 source: str | None = None) -> None:
        if source is None:
            source = program_source(program)
        elif not re.fullmatch(r"[A-Za-z0-9_.-]+", program):
            raise ValueError(f"program: a name of letters, digits, '_', '.' and '-', got {program!r}")
        self.program = program
        self.source = source
        self.tools = toolchain or find_toolchain()
        self.timeout_s = float(timeout_s)
        if cache_dir is True:
            cache_dir = default_cache_dir()
        self.cache_dir = Path(cache_dir) if cache_dir not in (None, False) else None
        self._key = _digest(self.tools.version, self.source, " ".join(FRONTEND_FLAGS),
                            " ".join(BACKEND_FLAGS))
        self._mem: dict[str, Evaluation] = {}
        self._runs: dict[str, tuple[float, bool, str]] = {}
        self._lock = threading.Lock()
        self.n_runs = 0  # programs built and run (not served by a cache)
        self.n_opt = 0  # opt invocations
        self._work = Path(tempfile.mkdtemp(prefix=f"lap3-{program}-"))
        self._bc = self._work / "base.bc"
        src = self._work / f"{program}.c"
        src.write_text(self.source)
        err = self._call([self.tools.clang, *FRONTEND_FLAGS, str(src), "-o", str(self._bc)])
        if err:
            raise RuntimeError(f"compiler task {program}: emitting IR failed: {err}")
        self._expected: str | None = None
        self._o0_cost = 0.0
        o0 = self.evaluate_pipeline("")
        if not o0.ok:
            raise RuntimeError(f"compiler task {program}: the unoptimised program fails: {o0.reason}")
        self._o0_cost = o0.cost
        self.o0 = o0
        self.o3 = self.evaluate_pipeline(O3_PIPELINE)
        self._o3_novec: Evaluation | None = None

    @property
    def o3_novec(self) -> Evaluation:
        """-O3 without its vectorisers (:func:`~lap3.envs.compiler.passes.without_passes` of
        the pipeline ``opt`` prints for ``default<O3>``), evaluated on first use: the reference
        closest to the paper's HLS target, which gains nothing from vectorising."""
        if self._o3_novec is None:
            out = subprocess.run([self.tools.opt, "-passes=" + O3_PIPELINE, "-print-pipeline-passes",
                                  "-disable-output", str(self._bc)], capture_output=True, text=True,
                                 timeout=self.timeout_s, check=False)
            if out.returncode != 0 or not out.stdout.strip():
                raise RuntimeError(f"compiler task {self.program}: opt did not print the -O3 pipeline: "
                                   f"{out.stderr.strip()[:200]}")
            self._o3_novec = self.evaluate_pipeline(without_passes(out.stdout.strip()))
        return self._o3_novec

    def __del__(self) -> None:
        shutil.rmtree(getattr(self, "_work", ""), ignore_errors=True)

    @property
    def fail_cost(self) -> float:
        """What a failing sequence costs."""
        return FAIL_FACTOR * self._o0_cost

    # -- running tools -------------------------------------------------------------------
    def _call(self, cmd: list[str], cwd: Path | None = None) -> str:
        """Run a tool; "" on success, else a one-line reason."""
        try:
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=self.timeout_s,
                                 cwd=cwd, check=False)
        except subprocess.TimeoutExpired:
            return f"{Path(cmd[0]).name} timed out after {self.timeout_s:g} s"
        if out.returncode != 0:
            msg = (out.stderr or out.stdout).strip().splitlines()
            first = next((m for m in msg if "error" in m.lower()), msg[0] if msg else "")
            return f"{Path(cmd[0]).name} failed (exit {out.returncode}): {first[:200]}"
        return ""

    def _run(self, ir_file: Path, d: Path) -> tuple[float, bool, str]:
        """Build and run optimised IR: (executed instructions, ok, reason)."""
        obj, exe, log = d / "p.o", d / "p", d / "callgrind.log"
        err = self._call([self.tools.llc, *BACKEND_FLAGS, str(ir_file), "-o", str(obj)])
        if err:
            return 0.0, False, f"compile: {err}"
        err = self._call([self.tools.clang, "-static", str(obj), "-o", str(exe)])
        if err:
            return 0.0, False, f"link: {err}"
        cmd = [self.tools.valgrind, "--tool=callgrind", "--callgrind-out-file=/dev/null",
               "--toggle-collect=main", f"--log-file={log}", str(exe)]
        try:
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=self.timeout_s,
                                 cwd=d, env=_RUN_ENV, check=False)
        except subprocess.TimeoutExpired:
            return 0.0, False, f"run timed out after {self.timeout_s:g} s"
        text = log.read_text(errors="replace") if log.exists() else ""
        if "terminating with default action of signal" in text:
            sig = re.search(r"signal (\d+)", text)
            return 0.0, False, f"crashed (signal {sig.group(1) if sig else '?'})"
        if out.returncode != 0:
            return 0.0, False, f"wrong result (exit {out.returncode})"
        if self._expected is not None and out.stdout != self._expected:
            return 0.0, False, "wrong result (output differs from -O0)"
        m = _COLLECTED.search(text)
        if not m:
            return 0.0, False, "no instruction count in callgrind's log"
        if self._expected is None:
            self._expected = out.stdout
        return float(m.group(1)), True, ""

    # -- caching ---------------------------------------------------------------------------
    def _path(self, kind: str, key: str) -> Path | None:
        if self.cache_dir is None:
            return None
        return self.cache_dir / self.program / kind / f"{key}.json"

    def _load(self, kind: str, key: str) -> dict[str, Any] | None:
        p = self._path(kind, key)
        if p is None or not p.exists():
            return None
        try:
            data: dict[str, Any] = json.loads(p.read_text())
            return data
        except (OSError, ValueError):
            return None  # a damaged entry is recomputed

    def _store(self, kind: str, key: str, data: dict[str, Any]) -> None:
        p = self._path(kind, key)
        if p is None:
            return
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            tmp = p.with_suffix(f".{os.getpid()}.{threading.get_ident()}.tmp")
            tmp.write_text(json.dumps(data))
            os.replace(tmp, p)
        except OSError:
            pass  # a read-only or full cache directory only costs speed

    # -- evaluation -----------------------------------------------------------------------
    def evaluate(self, actions: Sequence[int]) -> Evaluation:
        """Evaluate a sequence of action indices (see :mod:`lap3.envs.compiler.passes`)."""
        return self.evaluate_pipeline(pipeline(actions))

    def evaluate_pipeline(self, passes: str) -> Evaluation:
        """Evaluate an ``opt -passes=`` pipeline ("" = no pass, the -O0 baseline)."""
        key = _digest(self._key, passes)
        with self._lock:
            hit = self._mem.get(key)
        if hit is not None:
            return Evaluation(**{**asdict(hit), "cached": True})
        stored = self._load("seq", key)
        if stored is not None and self._expected is not None:
            ev = Evaluation(**{**stored, "cached": True})
            with self._lock:
                self._mem[key] = ev
            return ev
        ev = self._evaluate(passes)
        with self._lock:
            self._mem[key] = ev
        if not ev.reason.endswith(" s") or ev.ok:  # timeouts depend on the machine's load
            self._store("seq", key, {k: v for k, v in asdict(ev).items() if k != "cached"})
        return ev

    def _evaluate(self, passes: str) -> Evaluation:
        d = Path(tempfile.mkdtemp(dir=self._work))
        try:
            ir = d / "opt.ll"
            with self._lock:
                self.n_opt += 1
            cmd = [self.tools.opt, "-S", str(self._bc), "-o", str(ir)]
            err = self._call([*cmd[:1], f"-passes={passes}", *cmd[1:]] if passes else cmd)
            if err:
                return Evaluation(self.fail_cost, 0, [], False, f"opt: {err}")
            text = ir.read_text()
            counts = ir_counts(text)
            n_ir = int(counts[self._instr_col])
            ir_key = hashlib.sha256(text.encode()).hexdigest()
            with self._lock:
                run = self._runs.get(ir_key)
            if run is None and self._expected is not None:
                stored = self._load("ir", _digest(self._key, ir_key))
                if stored is not None:
                    run = (float(stored["cost"]), bool(stored["ok"]), str(stored["reason"]))
            if run is None:
                with self._lock:
                    self.n_runs += 1
                run = self._run(ir, d)
                if run[1] or not run[2].endswith(" s"):
                    self._store("ir", _digest(self._key, ir_key),
                                {"cost": run[0], "ok": run[1], "reason": run[2]})
            with self._lock:
                self._runs[ir_key] = run
            cost, ok, reason = run
            return Evaluation(cost if ok else self.fail_cost, n_ir, counts.tolist(), ok, reason)
        finally:
            shutil.rmtree(d, ignore_errors=True)

    @property
    def _instr_col(self) -> int:
        from lap3.envs.compiler.features import OPCODES

        return len(OPCODES)

    def evaluate_many(self, sequences: Sequence[Sequence[int]], workers: int = 1) -> list[Evaluation]:
        """Evaluate several sequences, ``workers`` at a time (each runs its own processes)."""
        seqs = [list(s) for s in sequences]
        if workers <= 1 or len(seqs) <= 1:
            return [self.evaluate(s) for s in seqs]
        with ThreadPoolExecutor(max_workers=min(workers, len(seqs))) as pool:
            return list(pool.map(self.evaluate, seqs))

    def reference_counts(self) -> FloatArray:
        """The unoptimised program's raw feature counts."""
        return np.asarray(self.o0.counts, dtype=float)
