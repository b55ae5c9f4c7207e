#!/usr/bin/env bash
# Create (or refresh) the suite's one shared Python environment in .venv.
#
# Every nox session and every README command uses this environment, so torch and the
# CUDA libraries it ships are installed once, not per session. uv links from its cache,
# so a warm re-run takes seconds. Idempotent: re-running only installs what changed.
set -euo pipefail
cd "$(dirname "$0")/.."

PY="${FGBENCH_PYTHON:-python3}"
if ! command -v uv >/dev/null 2>&1; then
    echo "bootstrap: installing uv with $PY -m pip" >&2
    "$PY" -m pip install --quiet "uv>=0.4"
fi
UV="$(command -v uv || echo "$("$PY" -c 'import sysconfig;print(sysconfig.get_path("scripts"))')/uv")"

stamp=.venv/.fgbench-installed
if [ -f "$stamp" ] && [ "$stamp" -nt pyproject.toml ] && [ -x .venv/bin/python ]; then
    exit 0
fi
if [ ! -x .venv/bin/python ]; then
    echo "bootstrap: creating .venv" >&2
    "$UV" venv --quiet --python "$PY" .venv
fi
echo "bootstrap: installing the suite and its dependencies into .venv (cold: ~2-5 min, ~10 GB)" >&2
VIRTUAL_ENV="$PWD/.venv" "$UV" pip install --quiet --python .venv/bin/python -e ".[dev]"
touch "$stamp"
