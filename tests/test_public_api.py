"""The flat public API: every name ``viewgrasp/__init__.py`` re-exports imports and works."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest

import viewgrasp


def _reexported_names() -> list[str]:
    """Names bound in ``viewgrasp/__init__.py`` by imports, defs and ``__all__``."""
    tree = ast.parse(Path(viewgrasp.__file__).read_text())
    names: set[str] = set(getattr(viewgrasp, "__all__", ()))
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.module != "__future__":
            names.update(alias.asname or alias.name for alias in node.names)
        elif isinstance(node, ast.FunctionDef | ast.ClassDef):
            names.add(node.name)
    return sorted(n for n in names if not n.startswith("_"))


PUBLIC = _reexported_names()


def test_the_public_api_is_not_empty() -> None:
    assert len(PUBLIC) > 20
    for expected in ("run_episode", "EpisodeResult", "look_at", "ViewgraspError", "PcaPlanner"):
        assert expected in PUBLIC


@pytest.mark.parametrize("name", PUBLIC)
def test_every_public_name_imports(name: str) -> None:
    assert getattr(viewgrasp, name) is not None
    namespace: dict[str, object] = {}
    exec(f"from viewgrasp import {name}", namespace)
    assert namespace[name] is getattr(viewgrasp, name)


def test_all_lists_only_real_names() -> None:
    for name in getattr(viewgrasp, "__all__", ()):
        assert hasattr(viewgrasp, name), name


def test_every_error_derives_from_the_root() -> None:
    errors = [obj for obj in vars(viewgrasp).values() if inspect.isclass(obj)]
    errors = [e for e in errors if issubclass(e, Exception)]
    assert {e.__name__ for e in errors} >= {
        "ViewgraspError",
        "ConfigError",
        "MeshError",
        "UnknownObjectError",
        "PerceptionError",
    }
    for error in errors:
        assert issubclass(error, viewgrasp.ViewgraspError)


def test_version() -> None:
    assert viewgrasp.__version__.count(".") == 2


def test_run_episode_returns_an_episode_result() -> None:
    result = viewgrasp.run_episode(object="bowl", pose=0, planner="pca", max_views=2)
    assert isinstance(result, viewgrasp.EpisodeResult)
    assert result.config == viewgrasp.EpisodeConfig(object="bowl", pose=0, max_views=2)
    assert 1 <= result.views <= 2
    assert result.stop_reason != "error", result.stop_detail
    assert result.object_name == "024_bowl"


def test_run_episode_options_are_keyword_only() -> None:
    with pytest.raises(TypeError):
        viewgrasp.run_episode("bowl", 0)  # type: ignore[call-arg]
