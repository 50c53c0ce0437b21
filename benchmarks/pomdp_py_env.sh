#!/usr/bin/env bash
# Creates benchmarks/.venv-pomdp-py: a venv of its own holding pomdp_py (from PyPI) for the
# side-by-side run in benchmarks/quality.py. pomdp_py is never a dependency of rospomdp; this
# venv is gitignored and nothing of the project is installed into it.
#
#   bash benchmarks/pomdp_py_env.sh            # create or update
#   PYTHON=python3.11 bash benchmarks/pomdp_py_env.sh
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
venv="$here/.venv-pomdp-py"
python="${PYTHON:-python3}"
# pomdp_py 1.3.5.1 is the current PyPI release (2024-03), pinned so that runs compare alike.
spec=("pomdp-py==1.3.5.1")

if [[ ! -x "$venv/bin/python" ]]; then
    "$python" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet "${spec[@]}"
"$venv/bin/python" -c "import importlib.metadata as m, pomdp_py, sys; print('pomdp_py', m.version('pomdp-py'), 'in', sys.prefix)"
