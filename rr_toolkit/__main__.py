"""``python -m rr_toolkit``: the same as the ``rr-toolkit`` command."""

from .cli import main

raise SystemExit(main())
