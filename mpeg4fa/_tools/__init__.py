"""Build tools of the project (not part of the runtime API): generators of committed
tables, golden files and figures, run as ``python -m mpeg4fa._tools.NAME``."""
