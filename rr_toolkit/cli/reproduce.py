"""``rr-toolkit reproduce ARGS``: the chapter's study, ``reproduce_chapter.main(ARGS)``.

The one verb the command line does not parse: every argument after ``reproduce`` is handed to
:mod:`rr_toolkit.studies.reproduce_chapter` unchanged (its own ``--help`` included).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

__all__ = ["register", "run_reproduce"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``reproduce`` to ``rr-toolkit --help`` (its flags are the study's)."""
    sub.add_parser(
        "reproduce",
        add_help=False,
        help="the main job: the chapter's three scenarios for every solver -> CSV, figures "
        "(its flags: rr-toolkit reproduce --help)",
        description="Same as 'python -m rr_toolkit.studies.reproduce_chapter ARGS': every "
        "argument after 'reproduce' is handed to that study unchanged.",
    )


def run_reproduce(argv: Sequence[str]) -> int:
    """``rr-toolkit reproduce ARGS``: ``reproduce_chapter.main(ARGS)``, ARGS unchanged."""
    from rr_toolkit.studies import reproduce_chapter

    return reproduce_chapter.main(list(argv))
