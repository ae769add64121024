"""requirements.lock pins, in a version pyproject.toml allows, every package pyproject.toml asks
for on the locked platform (CPython 3.11, x86_64 Linux): a dependency added without `make lock`
fails here, not on a fresh machine."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
LOCKED_PLATFORM: dict[str, str] = {
    **{str(k): str(v) for k, v in default_environment().items()},
    "sys_platform": "linux",
    "platform_machine": "x86_64",
    "python_version": "3.11",
    "extra": "",
}


def _locked() -> dict[str, Version]:
    text = (ROOT / "requirements.lock").read_text()
    pins = re.findall(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s\\;]+)", text, re.M)
    return {canonicalize_name(name): Version(version) for name, version in pins}


def _wanted() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    lines = [*project["dependencies"], *project["optional-dependencies"]["dev"]]
    requirements = [Requirement(line) for line in lines]
    return [r for r in requirements if r.marker is None or r.marker.evaluate(LOCKED_PLATFORM)]


def test_every_dependency_is_locked_in_its_range() -> None:
    locked = _locked()
    wanted = _wanted()
    assert len(wanted) > 10  # the parse found the lists
    missing = [str(r) for r in wanted if canonicalize_name(r.name) not in locked]
    assert not missing, f"not in requirements.lock (run `make lock`): {missing}"
    outside = [
        f"{r} (locked {locked[canonicalize_name(r.name)]})"
        for r in wanted
        if not r.specifier.contains(locked[canonicalize_name(r.name)], prereleases=True)
    ]
    assert not outside, f"locked outside pyproject.toml's range (run `make lock`): {outside}"


def test_every_pin_has_hashes() -> None:
    # `pip install --require-hashes` refuses a pin without one.
    blocks = re.split(r"\n(?=[A-Za-z0-9])", (ROOT / "requirements.lock").read_text())
    pins = [b for b in blocks if re.match(r"[A-Za-z0-9][A-Za-z0-9._-]*==", b)]
    assert len(pins) == len(_locked())
    unhashed = [b.split()[0] for b in pins if "--hash=sha256:" not in b]
    assert not unhashed, f"pins without hashes: {unhashed}"
