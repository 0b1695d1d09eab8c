"""Every Python package of the source tree is in pyproject's package list, so a wheel (a
worker's `pip install forgepath`) has all of it, not only an editable install."""

from __future__ import annotations

from pathlib import Path

import tomllib

ROOT = Path(__file__).parent.parent


def test_every_package_folder_is_listed_in_pyproject():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    folders = {name: ROOT / path for name, path in config["package-dir"].items()}
    listed = set(config["packages"])
    found = set()
    for name, folder in folders.items():
        for init in folder.rglob("__init__.py"):
            relative = init.parent.relative_to(folder)
            found.add(".".join((name, *relative.parts)) if relative.parts else name)
    nested = {n for n in found if any(n != top and n.startswith(top + ".") for top in folders) or n in folders}
    assert nested - listed == set(), f"packages missing from pyproject.toml: {sorted(nested - listed)}"
    assert listed - found == set(), f"listed packages without a folder: {sorted(listed - found)}"
