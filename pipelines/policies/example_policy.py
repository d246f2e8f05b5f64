#!/usr/bin/env python3
"""An example policy for `momo-data rollout --policy pipelines/policies/example.toml`, in the
standard library only: it holds the arm where it is (every chunk repeats the observed qpos).
Policy protocol v1 (README, "rollout"): JSON header lines on stdin — `reset`, `observe` (its
camera images follow as `payload_bytes` raw HWC uint8 bytes), `close` — and one JSON line
answer on stdout for each `reset` (`ready`) and `observe` (`chunk`). Log to stderr."""
import json
import sys


def main():
    inp, out = sys.stdin.buffer, sys.stdout
    chunk = 10
    for line in iter(inp.readline, b""):
        msg = json.loads(line)
        if msg["type"] == "close":
            return
        if msg["type"] == "reset":
            chunk = int(msg["params"].get("chunk", chunk))
            print(f"episode {msg['episode']}: {msg['task']} at s = {msg['mode_scaler']}", file=sys.stderr)
            out.write(json.dumps({"type": "ready"}) + "\n")
            out.flush()
            continue
        images = inp.read(msg["payload_bytes"])      # cameras, as listed in msg["images"]
        assert len(images) == msg["payload_bytes"]
        out.write(json.dumps({"type": "chunk", "actions": [msg["qpos"]] * chunk}) + "\n")
        out.flush()


if __name__ == "__main__":
    main()
