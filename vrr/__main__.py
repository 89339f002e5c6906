"""``python -m vrr``: the command line, as the ``vrr`` script (vrr.cli.main)."""

from vrr.cli.main import main

raise SystemExit(main())
