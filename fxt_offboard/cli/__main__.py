"""``python -m fxt_offboard.cli``: the ``fxt`` command."""

from fxt_offboard.cli.launch import main

raise SystemExit(main())
