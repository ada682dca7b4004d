"""The column numbers of a chain array (:mod:`rr_toolkit.model._chain_kernels` gives the layout).

Their own module, imported by both :mod:`rr_toolkit.model.chain` (which builds the arrays and
imports no numba) and the kernels (which numba compiles with these as constants).
"""

from __future__ import annotations

__all__ = [
    "AXIS",
    "FIXED",
    "KIND",
    "PARENT",
    "PRISMATIC",
    "REVOLUTE",
    "THETA",
    "TRANSLATION",
    "WIDTH",
]

#: Joint kinds in column :data:`KIND` of a chain array.
FIXED, REVOLUTE, PRISMATIC = 0, 1, 2
#: First columns of a chain row's fields: the rotation in columns 0-8, then these.
AXIS, TRANSLATION, PARENT, KIND, THETA = 9, 12, 15, 16, 17
#: Columns of a chain array.
WIDTH = 18
