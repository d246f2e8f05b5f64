#!/bin/sh
# The command of policy.toml and act.toml: find a Python with lerobot and torch, then serve the
# policy protocol or run lerobot-train as a trainer. The interpreter is $MOMO_LEROBOT_PYTHON, else trainers/lerobot/.venv (the README's
# set-up command makes it), else python3 on PATH.
here=$(cd "$(dirname "$0")" && pwd)
setup="python3.12 -m venv $here/.venv && $here/.venv/bin/pip install 'lerobot[dataset,training]'"
py=${MOMO_LEROBOT_PYTHON:-}
if [ -z "$py" ]; then
  if [ -x "$here/.venv/bin/python" ]; then py="$here/.venv/bin/python"; else py=python3; fi
fi
if ! command -v "$py" >/dev/null 2>&1; then
  echo "lerobot policy: no Python interpreter \"$py\". Set it up with: $setup (or set MOMO_LEROBOT_PYTHON)" >&2
  exit 3
fi
# find_spec looks the packages up without importing them (importing torch alone takes 2 s,
# paid again by the real start)
if ! "$py" -c "import sys, importlib.util as u; sys.exit(any(u.find_spec(m) is None for m in sys.argv[1:]))" lerobot torch 2>/dev/null; then
  echo "lerobot policy: $py cannot import lerobot and torch. Set it up with: $setup (or set MOMO_LEROBOT_PYTHON to a Python that has them)" >&2
  exit 3
fi
# `run.sh train` runs lerobot-train as a momo-data trainer; plain `run.sh` serves the policy.
case "${1:-}" in
  train) cd "$here" && exec "$py" momo_lerobot_train.py ;;
  *) cd "$here" && exec "$py" momo_lerobot_policy.py ;;
esac
