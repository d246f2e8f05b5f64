#!/bin/sh
# The command of the MoMo specs (momo.toml, momo-paper.toml, policy.toml): find a Python with
# torch and run the trainer-protocol entry point (or, with `policy`, the policy's). The
# interpreter is $MOMO_PYTHON, else trainers/momo/.venv (the README's set-up command makes
# it), else python3 on PATH.
here=$(cd "$(dirname "$0")" && pwd)
setup="python3 -m venv $here/.venv && $here/.venv/bin/pip install -e $here"
py=${MOMO_PYTHON:-}
if [ -z "$py" ]; then
  if [ -x "$here/.venv/bin/python" ]; then py="$here/.venv/bin/python"; else py=python3; fi
fi
if ! command -v "$py" >/dev/null 2>&1; then
  echo "momo: no Python interpreter \"$py\". Set it up with: $setup (or set MOMO_PYTHON)" >&2
  exit 3
fi
# find_spec looks the packages up without importing them (importing torch alone takes 2 s,
# paid again by the real start)
if ! "$py" -c "import sys, importlib.util as u; sys.exit(any(u.find_spec(m) is None for m in sys.argv[1:]))" torch numpy h5py pyarrow safetensors 2>/dev/null; then
  echo "momo: $py cannot import torch, numpy, h5py, pyarrow and safetensors. Set it up with: $setup (or set MOMO_PYTHON to a Python that has them)" >&2
  exit 3
fi
# `run.sh policy` serves the policy protocol (rollout); plain `run.sh` trains.
case "${1:-}" in
  policy) cd "$here" && exec "$py" -m momo_torch.policy ;;
  *) cd "$here" && exec "$py" -m momo_torch.train ;;
esac
