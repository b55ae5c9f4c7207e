#!/usr/bin/env bash
# The README's main job: system set-up, the shared .venv, then a short real run of the
# smoke profile that ends by printing its results table (see `nox -s demo`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-system.sh
bash scripts/bootstrap.sh
exec .venv/bin/python -m nox --no-venv -s demo -- "$@"
