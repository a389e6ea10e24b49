"""run.mcap read by Foxglove's own Python reader (the `mcap` package), independent of the
Rust crate that wrote it: prints, as JSON, each chunk's compression, the messages per topic
and each topic's first log time, for tests/mcap.rs to compare with log.csv."""

import json
import sys

from mcap.reader import make_reader


def main(path):
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        chunks = [c.compression for c in summary.chunk_indexes]
        counts, first = {}, {}
        for schema, channel, message in reader.iter_messages():
            json.loads(message.data)
            json.loads(schema.data)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            first.setdefault(channel.topic, message.log_time)
    print(json.dumps({"chunks": chunks, "counts": counts, "first": first}))


if __name__ == "__main__":
    main(sys.argv[1])
