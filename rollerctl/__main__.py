"""``python -m rollerctl``: the same as the ``rollerctl`` command."""

from rollerctl.cli import main

raise SystemExit(main())
