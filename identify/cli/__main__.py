"""`python -m tbsjax.identify.cli`: the `identify` command."""

from ._main import main

raise SystemExit(main())
