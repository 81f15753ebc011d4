#!/usr/bin/env bash
# Regenerate constraints.txt from the current .venv after changing dependencies in pyproject.toml.
set -euo pipefail
cd "$(dirname "$0")/.."
{
  echo "# Exact versions the set-up installs (constraints for pip; regenerate with scripts/lock.sh)."
  echo "# torch is installed first as the CPU wheel 2.13.0; GPU users bring their own build."
  .venv/bin/pip freeze --exclude-editable | grep -v -E '^(lgrl|torch)=='
} > constraints.txt
