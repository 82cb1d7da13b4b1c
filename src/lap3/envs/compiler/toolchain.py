"""The compiler task's toolchain (docs/tasks.md §10): LLVM 19's ``clang``, ``opt`` and ``llc``, and
``valgrind``.

Debian's ``clang-19``, ``llvm-19`` and ``valgrind`` packages provide them (``make toolchain``
installs them). :func:`find_toolchain` locates the programs once per process; a missing one
raises :class:`ToolchainError`, which names the tool and the command that installs it.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
from dataclasses import dataclass

LLVM_VERSION = 19
"""The LLVM release the pass pipelines are written for (new pass manager syntax of LLVM 19)."""
INSTALL_HINT = "apt-get install clang-19 llvm-19 valgrind (or `make toolchain` in lap3's checkout)"
"""How to install the toolchain on Debian 12 and Ubuntu 24.04."""


class ToolchainError(RuntimeError):
    """A program of the compiler toolchain is missing or unusable."""


@dataclass(frozen=True)
class Toolchain:
    """Absolute paths of the programs the compiler task runs.

    Attributes:
        clang: C front end and linker driver (``clang-19``).
        opt: LLVM IR optimiser (``opt-19``), which applies the pass sequences.
        llc: LLVM code generator (``llc-19``).
        valgrind: ``valgrind``, whose ``callgrind`` tool counts executed instructions.
        version: One line naming the versions (part of every cache key).
    """

    clang: str
    opt: str
    llc: str
    valgrind: str
    version: str

    @property
    def digest(self) -> str:
        """A short hash of :attr:`version` (cache keys change with the toolchain)."""
        return hashlib.sha256(self.version.encode()).hexdigest()[:16]


def _which(names: tuple[str, ...], dirs: tuple[str, ...] = ()) -> str | None:
    for name in names:
        for d in dirs:
            p = os.path.join(d, name)
            if os.access(p, os.X_OK):
                return p
        found = shutil.which(name)
        if found:
            return found
    return None


def _first_line(cmd: list[str]) -> str:
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=30, check=False)
    except OSError as exc:
        raise ToolchainError(f"compiler toolchain: cannot run {cmd[0]}: {exc}") from exc
    text = (out.stdout or out.stderr).strip().splitlines()
    return text[0].strip() if text else ""


@functools.lru_cache(maxsize=1)
def find_toolchain() -> Toolchain:
    """The installed toolchain (LLVM 19 and valgrind).

    Raises:
        ToolchainError: naming each missing program and how to install it.
    """
    llvm_bin = (f"/usr/lib/llvm-{LLVM_VERSION}/bin",)
    found = {
        "clang": _which((f"clang-{LLVM_VERSION}",)) or _which(("clang",), llvm_bin),
        "opt": _which((f"opt-{LLVM_VERSION}",)) or _which(("opt",), llvm_bin),
        "llc": _which((f"llc-{LLVM_VERSION}",)) or _which(("llc",), llvm_bin),
        "valgrind": _which(("valgrind",)),
    }
    missing = [k for k, v in found.items() if v is None]
    if missing:
        raise ToolchainError(f"compiler toolchain: {', '.join(missing)} not found "
                             f"(LLVM {LLVM_VERSION} and valgrind are needed); install with: {INSTALL_HINT}")
    paths = {k: str(v) for k, v in found.items()}
    versions = []
    for key in ("clang", "opt", "llc"):
        line = _first_line([paths[key], "--version"])
        if key != "clang":  # opt/llc print "Debian LLVM version 19.1.7" on their 2nd line
            out = subprocess.run([paths[key], "--version"], capture_output=True, text=True,
                                 timeout=30, check=False).stdout
            line = next((s.strip() for s in out.splitlines() if "version" in s.lower()), line)
        if f"version {LLVM_VERSION}." not in line:
            raise ToolchainError(f"compiler toolchain: {paths[key]} is not LLVM {LLVM_VERSION} "
                                 f"({line or 'no version'}); install with: {INSTALL_HINT}")
        versions.append(line)
    versions.append(_first_line([paths["valgrind"], "--version"]))
    return Toolchain(**paths, version=" | ".join(versions))
