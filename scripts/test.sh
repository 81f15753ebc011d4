#!/usr/bin/env bash
# The test command: set up (idempotent), lint, format check, type check, then the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH"
ruff check src tests
ruff format --check src tests
mypy
python -m pytest "$@"
