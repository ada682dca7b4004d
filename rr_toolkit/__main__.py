"""``python -m rr_toolkit``: the same as the ``rr-toolkit`` command."""

from rr_toolkit.cli import main

raise SystemExit(main())
