"""Task families and import errors: only a missing third-party extra makes a family unavailable
(naming ``pip install lap3[extra]``); a broken lap3 module fails loudly instead of vanishing."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator

import pytest

from lap3.tasks.registry import TASK_FAMILIES, available_tasks, register_task_family, task_family


def _never_built(name: str, **kwargs: object) -> object:
    raise AssertionError("not called")


@pytest.fixture
def family() -> Iterator[Callable[[Callable[[], list[str]]], None]]:
    """Register a throw-away family ``test-imports`` with the given ``names``."""
    def register(names: Callable[[], list[str]]) -> None:
        register_task_family("test-imports", names, _never_built)

    yield register
    TASK_FAMILIES.pop("test-imports", None)


def _raiser(error: ImportError) -> Callable[[], list[str]]:
    def names() -> list[str]:
        raise error

    return names


@pytest.mark.parametrize("error", [
    ModuleNotFoundError("No module named 'minigrid'", name="minigrid"),
    ModuleNotFoundError("No module named 'minigrid.envs'", name="minigrid.envs"),
])
def test_missing_extra_makes_the_family_unavailable(family, error: ImportError) -> None:
    family(_raiser(error))
    assert available_tasks()["test-imports"] == []
    with pytest.raises(ValueError, match=r"unavailable task families: .*test-imports.*"
                                         r"pip install lap3\[minigrid\]"):
        task_family("no-such-task")


def test_install_hint_wrapper_counts_as_missing_extra(family) -> None:
    """lap3's wrappers raise a plain ImportError with the hint *from* the missing module."""
    def names() -> list[str]:
        try:
            raise ModuleNotFoundError("No module named 'minigrid'", name="minigrid")
        except ImportError as exc:
            raise ImportError("MiniGrid tasks need: pip install 'lap3[minigrid]'") from exc

    family(names)
    assert available_tasks()["test-imports"] == []


@pytest.mark.parametrize("error", [
    ModuleNotFoundError("No module named 'lap3.envs.gone'", name="lap3.envs.gone"),
    ImportError("cannot import name 'X' from 'lap3.envs.nav.sim'", name="lap3.envs.nav.sim"),
    ImportError("a plain ImportError with no missing module behind it"),
    ModuleNotFoundError("No module named 'numpyy'", name="numpyy"),  # no extra's module: a typo
    ImportError("cannot import name 'Y' from 'minigrid'", name="minigrid"),  # an incompatible extra
])
def test_other_import_errors_propagate(family, error: ImportError) -> None:
    family(_raiser(error))
    with pytest.raises(ImportError) as info:
        available_tasks()
    assert info.value is error
    with pytest.raises(ImportError) as info:
        task_family("no-such-task")
    assert info.value is error


def test_broken_lap3_task_module_is_not_swallowed(monkeypatch: pytest.MonkeyPatch) -> None:
    """The navigation family's own simulator failing to import is an error, not 'unavailable'."""
    assert "MazeS3" in available_tasks()["nav"]
    monkeypatch.setitem(sys.modules, "lap3.envs.nav.sim", None)  # importing it now raises
    with pytest.raises(ModuleNotFoundError, match=r"lap3\.envs\.nav\.sim"):
        available_tasks()
    with pytest.raises(ModuleNotFoundError, match=r"lap3\.envs\.nav\.sim"):
        task_family("MazeS3")


def test_missing_minigrid_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "minigrid", None)  # as if the extra were not installed
    assert available_tasks()["minigrid"] == []
    with pytest.raises(ValueError, match=r"minigrid \(.*pip install lap3\[minigrid\]\)"):
        task_family("MiniGrid-No-Such-Task")
