"""The compiler phase-ordering task (appendix H.2): toolchain, programs, evaluation, features."""

from __future__ import annotations

import os
import pickle
import subprocess
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from lap3.envs.compiler import features as F
from lap3.envs.compiler import toolchain as tc
from lap3.envs.compiler.environment import FAIL_FACTOR, PROGRAMS, CompilerEnv, program_source
from lap3.envs.compiler.passes import (
    N_PASSES,
    PASSES,
    TRAJECTORY_LENGTH,
    flags,
    parse_flags,
    pipeline,
    without_passes,
)
from lap3.tasks.compiler import CompilerObjective
from lap3.tasks.registry import make_task

try:
    tc.find_toolchain()
    _MISSING = ""
except tc.ToolchainError as exc:
    _MISSING = str(exc)

if _MISSING and os.environ.get("LAP3_REQUIRE_EXTRAS", "") in ("", "0"):
    pytest.skip(f"compiler toolchain missing: {_MISSING}", allow_module_level=True)

MEM2REG = [38]  # -mem2reg alone
# A sequence that keeps the program correct and cuts its count well below -O0's.
GOOD = parse_flags("-sroa -inline -mem2reg -instcombine -simplifycfg -gvn -licm -loop-rotate "
                   "-indvars -instcombine -simplifycfg -dse -adce")

# A program whose result depends on signed overflow (undefined behaviour): unoptimised it wraps,
# and instcombine folds x + 1 > x to true, so the optimised program prints another result; the
# second one then dereferences a null pointer.
UB_WRONG = r"""
#include <stdio.h>
#include <limits.h>
int big = INT_MAX;
int f(int x) { return x + 1 > x; }
int main(void) { int r = f(big); printf("%d\n", r); return 0; }
"""
UB_EXIT = UB_WRONG.replace("return 0;", "return r;")
UB_CRASH = r"""
#include <stdio.h>
#include <limits.h>
int big = INT_MAX;
int *nothing = 0;
int f(int x) { return x + 1 > x; }
int main(void) { if (f(big)) *nothing = 1; printf("ok\n"); return 0; }
"""


@pytest.fixture(scope="module")
def envs() -> dict[str, CompilerEnv]:
    return {p: CompilerEnv(p, cache_dir=None) for p in PROGRAMS}


def test_pass_list_is_autophase_and_every_pass_runs(envs: dict[str, CompilerEnv]) -> None:
    assert N_PASSES == 46 and TRAJECTORY_LENGTH == 45
    assert [p.flag for p in PASSES].count("-functionattrs") == 2
    assert flags(parse_flags("-gvn -mem2reg -terminate")) == ["-gvn", "-mem2reg", "-terminate"]
    assert pipeline([45, 45]) == ""  # -terminate is a no-op
    env = envs["qsort"]
    for i, p in enumerate(PASSES):
        ev = env.evaluate([i])
        assert ev.ok, f"pass {i} {p.flag}: {ev.reason}"
    # each pass that still exists runs under its own name (flags and LLVM 19 names differ only
    # by dashes: -lowerinvoke is lower-invoke); the four renamed ones say so
    for p in PASSES:
        if not p.note:
            assert p.flag.replace("-", "") in p.pipeline.replace("-", ""), p
    assert sum(bool(p.note) for p in PASSES) == 6  # 4 successors, the duplicate, -terminate
    with pytest.raises(ValueError, match="not in 0..45"):
        pipeline([46])
    with pytest.raises(ValueError, match="unknown pass"):
        parse_flags("-mem2reg -vectorize-everything")


def test_without_passes_on_hand_written_pipelines() -> None:
    text = ("function<eager-inv>(sroa<modify-cfg>,loop-vectorize<no-interleave-forced-only;>,"
            "instcombine),slp-vectorizer,function(vector-combine),cgscc(inline),BitcodeWriterPass")
    want = "function<eager-inv>(sroa<modify-cfg>,instcombine),function(),cgscc(inline)"
    assert without_passes(text) == want
    assert without_passes("a,b", names=("a",)) == "b"
    assert without_passes("function(x,a),a", names=("a",)) == "function(x)"
    with pytest.raises(ValueError, match="unbalanced"):
        without_passes("function(a")


def test_o3_without_vectorisers_is_valid_and_slower_on_matmul(envs: dict[str, CompilerEnv]) -> None:
    env = envs["matmul"]
    nv = env.o3_novec
    assert nv.ok, nv.reason
    # matmul's inner loop is vectorised by -O3: without the vectorisers it executes more
    # instructions; qsort has nothing to vectorise, so both pipelines give the same count
    assert nv.cost > 1.2 * env.o3.cost
    assert envs["qsort"].o3_novec.cost == envs["qsort"].o3.cost
    assert env.o3_novec is nv  # evaluated once


@pytest.mark.parametrize("program", PROGRAMS)
def test_every_program_checks_itself_at_o0_and_o3(envs: dict[str, CompilerEnv], program: str) -> None:
    env = envs[program]
    assert env.o0.ok and env.o3.ok, (env.o0.reason, env.o3.reason)
    assert env._expected is not None and env._expected.startswith("checksum ")
    # -O3 does less work than -O0, and the programs are of the documented size
    assert env.o3.cost < env.o0.cost
    assert 3e5 <= env.o0.cost <= 6e6, env.o0.cost
    # each program exits 0 only when it is right: a corrupted expected checksum fails natively
    src = program_source(program)
    assert "Written for lap3" in src


def test_program_rejects_a_wrong_result(tmp_path: Path) -> None:
    # The self-check is real: change the program's expected constant and it must exit non-zero.
    src = program_source("matmul")
    import re

    consts = re.findall(r"0x[0-9a-fA-F]{8}u?", src)
    assert consts, "matmul has no expected checksum constant"
    exe = tmp_path / "m"
    c = tmp_path / "m.c"
    tools = tc.find_toolchain()
    ok = subprocess.run([tools.clang, "-O1", str(_write(c, src)), "-o", str(exe)], check=False)
    assert ok.returncode == 0 and subprocess.run([str(exe)], capture_output=True).returncode == 0
    broken = 0
    for k in consts:
        bad = src.replace(k, "0x" + format(int(k[2:10], 16) ^ 1, "08x") + ("u" if k.endswith("u") else ""), 1)
        subprocess.run([tools.clang, "-O1", str(_write(c, bad)), "-o", str(exe)], check=True)
        broken += subprocess.run([str(exe)], capture_output=True).returncode != 0
    assert broken >= 1


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_known_sequence_is_reproduced_exactly(tmp_path: Path) -> None:
    a = CompilerEnv("sha", cache_dir=None).evaluate(GOOD)
    b = CompilerEnv("sha", cache_dir=None).evaluate(GOOD)
    assert a.ok and b.ok and not a.cached and not b.cached
    assert a.cost == b.cost and a.ir_instructions == b.ir_instructions and a.counts == b.counts
    o0 = CompilerEnv("sha", cache_dir=None).o0
    assert a.cost < 0.8 * o0.cost  # the sequence really optimises
    m2r = CompilerEnv("sha", cache_dir=None).evaluate(MEM2REG)
    assert a.cost < m2r.cost < o0.cost


def test_broken_sequences_score_worst_with_their_reason(tmp_path: Path) -> None:
    env = CompilerEnv("ub-wrong", source=UB_WRONG, cache_dir=None)
    assert env.o0.ok and env._expected == "0\n"
    ev = env.evaluate(parse_flags("-instcombine"))
    assert not ev.ok and ev.cost == FAIL_FACTOR * env.o0.cost
    assert ev.reason == "wrong result (output differs from -O0)"
    exits = CompilerEnv("ub-exit", source=UB_EXIT, cache_dir=None)
    assert exits.evaluate(parse_flags("-instcombine")).reason == "wrong result (exit 1)"
    crash = CompilerEnv("ub-crash", source=UB_CRASH, cache_dir=None)
    ev = crash.evaluate(parse_flags("-mem2reg -instcombine"))
    assert not ev.ok and "signal 11" in ev.reason and ev.cost == crash.fail_cost
    # the run goes on: a later sequence is evaluated normally
    assert crash.evaluate(parse_flags("-mem2reg")).ok
    # opt itself failing is a failure too, not an exception
    bad = env.evaluate_pipeline("function(no-such-pass)")
    assert not bad.ok and bad.reason.startswith("opt:") and bad.cost == env.fail_cost
    # so is a run past the time limit (not stored: it depends on the machine's load)
    env2 = CompilerEnv("sha", cache_dir=tmp_path)
    env2.timeout_s = 1e-3
    slow = env2.evaluate(GOOD)
    assert not slow.ok and "timed out" in slow.reason and slow.cost == env2.fail_cost
    env3 = CompilerEnv("sha", cache_dir=tmp_path)
    assert env3.evaluate(GOOD).ok


def test_cache_hits_do_not_rerun(tmp_path: Path) -> None:
    env = CompilerEnv("aes", cache_dir=tmp_path)
    runs0, opt0 = env.n_runs, env.n_opt
    first = env.evaluate(GOOD)
    assert env.n_runs == runs0 + 1 and env.n_opt == opt0 + 1 and not first.cached
    again = env.evaluate(list(GOOD))
    assert again.cached and again.cost == first.cost and env.n_runs == runs0 + 1 and env.n_opt == opt0 + 1
    # the same optimised program from another sequence: opt runs, the program does not
    padded = list(GOOD) + [45, 45]  # two no-ops: a different sequence, the same pipeline
    assert env.evaluate(padded).cached  # same pipeline text: a sequence-cache hit
    other = env.evaluate(GOOD + parse_flags("-lower-expect"))  # no expect intrinsics: same IR
    assert other.cost == first.cost and env.n_opt == opt0 + 2 and env.n_runs == runs0 + 1
    # a new process (here: a new env) reads the disk cache
    fresh = CompilerEnv("aes", cache_dir=tmp_path)
    r0, o0 = fresh.n_runs, fresh.n_opt
    hit = fresh.evaluate(GOOD)
    assert hit.cached and hit.cost == first.cost and (fresh.n_runs, fresh.n_opt) == (r0, o0)


def test_ir_features_on_a_hand_counted_module() -> None:
    ir = """
@g = global i32 0, align 4
@s = private constant [3 x i8] c"hi\\00"

define i32 @f(i32 %x) {
entry:
  %a = add nsw i32 %x, 1
  %n = sub i32 0, %x
  %c = icmp sgt i32 %a, 10
  br i1 %c, label %yes, label %no

yes:                                              ; preds = %entry
  %m = mul i32 %a, %x
  br label %no

no:                                               ; preds = %yes, %entry
  %p = phi i32 [ %a, %entry ], [ %m, %yes ]
  %l = load i32, ptr @g, align 4
  store i32 %p, ptr @g, align 4
  %r = tail call i32 @h(i32 %l)
  ret i32 %r
}

declare i32 @h(i32)
"""
    c = F.ir_counts(ir)
    assert c.shape == (F.N_FEATURES,)
    names = list(F.OPCODES) + list(F.STRUCTURE)
    got = {n: int(v) for n, v in zip(names, c, strict=True) if v}
    assert got == {"add": 1, "sub": 1, "icmp": 1, "br": 2, "mul": 1, "phi": 1, "load": 1,
                   "store": 1, "call": 1, "ret": 1, "instructions": 11, "functions": 1, "blocks": 3,
                   "blocks_lt15": 3, "blocks_no_phi": 2, "blocks_phi_1_3": 1, "phi_args": 2,
                   "binop_const": 2, "memory": 2, "globals": 2, "calls_nonvoid": 1}
    assert F.instruction_count(ir) == 11
    np.testing.assert_allclose(F.normalise(c, 5.0), c / 5.0)


def test_task_encoding_features_and_outcome(envs: dict[str, CompilerEnv]) -> None:
    task = make_task("compiler-sha", cache_dir=None)
    assert isinstance(task, CompilerObjective)
    task._env = envs["sha"]
    rng = np.random.default_rng(0)
    X = rng.standard_normal((3, task.dim))
    # plan row t's argmax is the t-th pass
    X[0] = -5.0
    X[0].reshape(45, 46)[np.arange(45), (np.arange(45) * 7) % 46] = 5.0
    acts = task.actions(X)
    assert acts.shape == (3, 45) and acts[0].tolist() == ((np.arange(45) * 7) % 46).tolist()
    ret, feats = task.evaluate(None, X)
    assert ret.shape == (3,) and feats is not None and feats.shape == (3, F.N_FEATURES)
    for i in range(3):
        ev = task.env.evaluate(acts[i].tolist())
        assert ret[i] == (task.env.o0.cost - ev.cost) / task.env.o0.cost
        np.testing.assert_allclose(feats[i], np.asarray(ev.counts) / task.env.o0.ir_instructions)
    out = task.outcome(X[1].reshape(45, 46))
    assert out["return"] == ret[1] and out["ratio_o3"] == pytest.approx(
        out["instructions"] / task.env.o3.cost)
    assert out["success"] == float(out["instructions"] <= task.env.o3.cost)
    none = CompilerObjective("sha", latent="none", cache_dir=None)
    assert none.evaluate(None, X[:1])[1] is None and none.partition_latent == "x"
    text = task.describe(X[0])
    assert "-O3" in text and flags(acts[0].tolist())[0] in text


def test_task_pickles_and_runs_in_worker_processes(tmp_path: Path) -> None:
    task = CompilerObjective("qsort", cache_dir=tmp_path, workers=2)
    X = np.random.default_rng(3).standard_normal((4, task.dim))
    serial, _ = task.evaluate(None, X)
    clone = pickle.loads(pickle.dumps(task))
    assert clone._env is None
    with ProcessPoolExecutor(2) as pool:
        parts = list(pool.map(task.__call__, [X[:2], X[2:]]))
    np.testing.assert_array_equal(np.concatenate([p[0] for p in parts]), serial)


def test_missing_tool_names_the_install_command(monkeypatch: pytest.MonkeyPatch) -> None:
    tc.find_toolchain.cache_clear()
    monkeypatch.setattr(tc.shutil, "which", lambda name: None if "valgrind" in name else "/usr/bin/" + name)
    try:
        with pytest.raises(tc.ToolchainError,
                           match="valgrind not found.*apt-get install clang-19 llvm-19 valgrind"):
            tc.find_toolchain()
    finally:
        tc.find_toolchain.cache_clear()
    with pytest.raises(ValueError, match="unknown program"):
        CompilerObjective("linpack", cache_dir=None)


def test_runner_tables_and_a_small_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from lap3.runner import ResultStore, get_experiment, run_experiment

    t8 = get_experiment("table8")
    rows = {s.row for s in t8.settings}
    assert rows == {"RS", "CMA-ES", "OpenTuner", "NGOpt", "LaP3"} and len(t8.settings) == 45
    lap3_row = next(s for s in t8.settings if s.row == "LaP3")
    opts = dict(lap3_row.options)
    assert opts["n_init"] == 5 and opts["batch_size"] == 1 and opts["latent"] == "features"
    assert dict(next(s for s in t8.settings if s.row == "NGOpt").options)["choices"] == 46
    nolat = next(s for s in get_experiment("table18").settings if s.row == "LaP3-nolatent")
    assert dict(nolat.options)["latent"] == "x" and dict(nolat.task_kwargs)["latent"] == "none"
    monkeypatch.setenv("LAP3_COMPILER_CACHE", str(tmp_path / "cache"))
    store = ResultStore(tmp_path / "r.sqlite")
    summary = run_experiment(get_experiment("compiler-small"), store, trials=1, workers=1)
    assert not summary.failures
    recs = store.records("compiler-small")
    assert len(recs) == 2 and all(r.nfev == 10 for r in recs)
    assert all(0.0 < r.metrics["return"] < 1.0 for r in recs)
