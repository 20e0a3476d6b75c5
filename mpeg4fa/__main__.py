"""``python -m mpeg4fa`` runs the command line."""

from mpeg4fa.cli import main

raise SystemExit(main())
