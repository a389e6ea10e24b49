"""Open-loop replay (`asv replay DIR --controller-bin PATH`): the frame layout of
`asv_node::replay`, the law's side. No iceoryx2 and no clock: the law sees exactly the inputs
it would have seen in the recorded run.

- hello: `ASVRPL01`, one byte n, the law's name in n bytes;
- each input frame, 136 bytes: k (u64), then dt, eta, nu, eta_ref, eta_ref_dot, eta_ref_ddot
  (16 f64), little-endian;
- each reply, 96 bytes: tau, then the nine gains in log order (f64, little-endian).
"""

import struct

from .law import ControlInput

HELLO_MAGIC = b"ASVRPL01"
INPUT = struct.Struct("<Q16d")
REPLY = struct.Struct("<12d")


def serve(law, stdin, stdout):
    """The hello, then one reply per input frame until stdin ends; returns the ticks answered."""
    name = law.name.encode("ascii")
    stdout.write(HELLO_MAGIC + bytes([len(name)]) + name)
    stdout.flush()
    ticks = 0
    while True:
        frame = stdin.read(INPUT.size)
        if len(frame) < INPUT.size:
            return ticks
        v = INPUT.unpack(frame)
        inp = ControlInput(v[0], v[1], v[2:5], v[5:8], v[8:11], v[11:14], v[14:17])
        cmd = law.step(inp)
        stdout.write(REPLY.pack(*cmd.tau, *cmd.gains))
        # `asv` waits for each reply before it sends the next frame.
        stdout.flush()
        ticks += 1
