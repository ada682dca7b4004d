"""Study scripts: each answers one question with a CSV table.

The studies are found by name in :data:`STUDIES`, a :class:`~rr_toolkit.core.registry.Registry`
of the entry-point group :data:`STUDY_ENTRY_POINT_GROUP`: each entry is a study module (with
``main(argv) -> exit status`` and ``build_parser()``), the built-ins declared in
``pyproject.toml`` and a third-party package's declared the same way.
"""

from __future__ import annotations

from types import ModuleType

from rr_toolkit.core.errors import RRToolkitError
from rr_toolkit.core.registry import Registry

__all__ = ["STUDIES", "STUDY_ENTRY_POINT_GROUP"]

#: The entry-point group of studies.
STUDY_ENTRY_POINT_GROUP = "rr_toolkit.studies"


def _study(name: str, value: str, module: object) -> ModuleType:
    """What a study entry point must hold: a module with ``main`` and ``build_parser``."""
    if not (
        isinstance(module, ModuleType)
        and callable(getattr(module, "main", None))
        and callable(getattr(module, "build_parser", None))
    ):
        raise RRToolkitError(
            f"study entry point {name!r} ({value}) holds {module!r}, not a study module with "
            "main(argv) and build_parser()"
        )
    return module


#: Studies by name (the module's name: ``python -m rr_toolkit.studies.NAME``).
STUDIES: Registry[ModuleType] = Registry(STUDY_ENTRY_POINT_GROUP, "study", check=_study)
