#!/usr/bin/env python3
"""Watch a remote-enabled run's state over Zenoh, with only the `eclipse-zenoh` package.

    python3 zenoh_tap.py tcp/127.0.0.1:7447 asv_0123456789abcdef_ [user:password]

Prints one line per state, `k x y psi`, and stops after the run's final state (or after 60 s
without one). The payload is the bridge's wire encoding (docs/remote.md): a 16-byte header
(magic b"ASVZ", u32 payload version, u64 run tag), then the StateSample as laid out in
docs/protocol.md. Multicast scouting and gossip are off: the client connects where it is told.
"""

import json
import queue
import struct
import sys

import zenoh

HEADER = struct.Struct("<4sIQ")  # magic, payload version, run tag
STATE = struct.Struct("<Q3d3dQQII")  # k, eta, nu, t_wake_ns, t_publish_ns, flags, active_epoch
FLAG_FINAL = 1


def config(endpoint, credentials):
    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("connect/endpoints", json.dumps([endpoint]))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/gossip/enabled", "false")
    if credentials:
        user, password = credentials.split(":", 1)
        c.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        c.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return c


def main(endpoint, run, credentials=None):
    tag = int(run.strip("_").split("_")[1], 16)
    samples = queue.Queue(maxsize=100_000)
    with zenoh.open(config(endpoint, credentials)) as session:
        session.declare_subscriber(f"asv/{run}/state", lambda s: samples.put(bytes(s.payload)))
        print("subscribed", flush=True)
        while True:
            payload = samples.get(timeout=60)
            if len(payload) != HEADER.size + STATE.size:
                continue
            magic, _version, run_tag = HEADER.unpack_from(payload)
            if magic != b"ASVZ" or run_tag != tag:
                continue
            k, x, y, psi, *_rest, flags, _epoch = STATE.unpack_from(payload, HEADER.size)
            print(k, x, y, psi, flush=True)
            if flags & FLAG_FINAL:
                return


if __name__ == "__main__":
    main(*sys.argv[1:])
