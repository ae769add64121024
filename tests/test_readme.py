"""The README tells the truth about the tree and its Explorer example runs as written."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

import numpy as np
import pytest

from frames import HOME, render_box_mm, write_png

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _tree_block() -> str:
    block = re.search(r"```\nsrc/viewgrasp/\n(.*?)```", README, re.S)
    assert block is not None, "the README prints the tree under 'The pipeline'"
    return block.group(1)


def _paths_in_tree(block: str) -> set[str]:
    """Paths of the modules and packages the tree drawing lists, e.g. ``sim/objects.py``."""
    paths, stack = set(), []
    for line in block.splitlines():
        m = re.match(r"^((?:│   |    )*)(?:├── |└── )(\S+)", line)
        assert m is not None, f"not a tree line: {line!r}"
        depth, name = len(m.group(1)) // 4, m.group(2)
        stack[depth:] = [name.rstrip("/")]
        paths.add("/".join(stack))
    return paths


def test_the_readme_tree_is_the_source_tree() -> None:
    src = ROOT / "src" / "viewgrasp"
    real = {
        str(p.relative_to(src))
        for p in src.rglob("*.py")
        if p.name != "__init__.py" and not p.name.startswith("_")
    }
    real |= {str(p.relative_to(src)) for p in src.iterdir() if p.is_dir()}
    real.discard("__pycache__")
    real = {r for r in real if "assets" not in r and "egg-info" not in r}
    assert _paths_in_tree(_tree_block()) == real


def test_the_readme_explorer_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    start = r"```python\n(import numpy as np\nfrom PIL import Image\n.*?)```"
    example = re.search(start, README, re.S)
    assert example is not None, "the README shows the Explorer on a depth image read from a file"
    depth_mm, _ = render_box_mm(HOME)
    write_png(tmp_path / "depth.png", depth_mm)
    np.save(tmp_path / "pose.npy", HOME)
    script = tmp_path / "example.py"
    script.write_text(example.group(1))
    monkeypatch.chdir(tmp_path)
    namespace = runpy.run_path(str(script))
    step = namespace["step"]
    assert step.view == 1 and step.points_seen > 100
    assert step.grasp is not None or step.next_T_world_cam is not None
