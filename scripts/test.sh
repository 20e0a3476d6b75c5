#!/usr/bin/env bash
# Create or update the virtual environment, install mpeg4fa with its test extras and the
# Debian packages the tests need (scripts/apt-packages.txt), then run ruff and the whole
# test suite. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/install-system-packages.sh

python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e '.[test]'
.venv/bin/ruff check .
.venv/bin/mypy
.venv/bin/python -m pytest "$@"
