#!/usr/bin/env bash
# The README's test command: system set-up, the shared .venv, then the default test suite
# (everything not marked slow or gpu) - the same pytest line as `nox -s tests`, called
# directly so that the run ends with pytest's summary. Extra arguments go to pytest,
# e.g. `-m slow`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-system.sh
bash scripts/bootstrap.sh
exec .venv/bin/python -m pytest -p no:cacheprovider "$@"
