"""Write ``robots/jaco2_j2n6s300_dh.urdf`` from the DH table in ``robots/jaco2.py``.

The kinematics are the chapter's DH table; the link masses, inertias and joint effort limits are
``jaco2.LINK_INERTIAS``, taken from example-robot-data's ``kinova.urdf`` (Kinova's published
JACO2 j2s6s200 figures) and mapped onto the DH links as documented there.  Run
``python robots/generate_jaco2_urdf.py`` after changing either; a test checks that the
committed URDF equals this script's output.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rr_toolkit.robots.jaco2 import urdf_text

DEFAULT_PATH = Path(__file__).with_name("jaco2_j2n6s300_dh.urdf")


def main(argv: list[str] | None = None) -> int:
    """Write the URDF (``--out`` overrides the committed location)."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=DEFAULT_PATH, help="where to write the URDF")
    args = parser.parse_args(argv)
    args.out.write_text(urdf_text(), encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
