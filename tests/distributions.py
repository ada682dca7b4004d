"""Tiny installed distributions for registry tests (solvers, robots, ...).

:func:`write_distribution` leaves in a folder what ``pip install`` of a plugin package leaves
behind: a module and a ``<name>-0.1.dist-info/`` with ``METADATA`` and an ``entry_points.txt``;
putting the folder on ``sys.path`` makes ``importlib.metadata`` find the entry points.
"""

from __future__ import annotations

import textwrap
from pathlib import Path


def write_distribution(root: Path, dist: str, source: str, group: str, entry_points: str) -> None:
    """Write module ``dist`` from ``source`` and a dist-info declaring ``entry_points``."""
    (root / f"{dist}.py").write_text(textwrap.dedent(source))
    info = root / f"{dist}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{group}]\n{entry_points}\n")
