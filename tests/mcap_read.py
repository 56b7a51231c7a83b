#!/usr/bin/env python3
"""An independent reader of pbf-server recordings, for tests/record.rs.

Reads an MCAP file with the Python `mcap` package (1.6.0) and decodes `/particles` through the
file's own protobuf FileDescriptorSet with `mcap-protobuf-support` (0.6.0), then prints one JSON
object: schemas, channels, message counts per topic, metadata, every frame's log time,
sequence, point count and positions, and for `/conformation` (a point cloud with the tensor's
fields) every message's sequence, fields, positions, largest stretch and how far its `stretch`
is from tr(c) - 3 computed here.

    python tests/mcap_read.py FILE [--stream]

`--stream` reads with NonSeekingReader in file order (what works on an unfinished file); the
default reads through the summary (make_reader().iter_messages), which needs a finished one.
"""

import json
import struct
import sys

from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader
from mcap_protobuf.decoder import DecoderFactory


partial = []


def read_all(messages):
    """Yields the messages, keeping those read so far in `partial`."""
    for item in messages:
        partial.append(item)
        yield item


def column(cloud, name, count):
    """The float32 field `name` of every point of a decoded PointCloud."""
    offset = next(field.offset for field in cloud.fields if field.name == name)
    stride = cloud.point_stride
    return [struct.unpack_from("<f", cloud.data, i * stride + offset)[0] for i in range(count)]


def conformation(message, cloud):
    """A `/conformation` message: its fields, points, and its stretch checked against the trace."""
    count = len(cloud.data) // cloud.point_stride
    names = [field.name for field in cloud.fields]
    axes = [column(cloud, axis, count) for axis in "xyz"]
    stretch = column(cloud, "stretch", count)
    xx, yy, zz = (column(cloud, name, count) for name in ("c_xx", "c_yy", "c_zz"))
    trace_error = max(
        (abs(s - (a + b + c - 3.0)) for s, a, b, c in zip(stretch, xx, yy, zz)), default=0.0
    )
    return {
        "sequence": message.sequence,
        "log_time": message.log_time,
        "fields": names,
        "stride": cloud.point_stride,
        "float32": all(field.type == 7 for field in cloud.fields),
        "points": count,
        "positions": [list(p) for p in zip(*axes)],
        "stretch_max": max(stretch, default=0.0),
        "trace_error": trace_error,
    }


def main() -> int:
    path = sys.argv[1]
    stream = "--stream" in sys.argv[2:]
    out = {
        "schemas": {},
        "channels": {},
        "counts": {},
        "metadata": {},
        "frames": [],
        "stats": [],
        "conformation": [],
    }
    with open(path, "rb") as f:
        reader = NonSeekingReader(f) if stream else make_reader(f, decoder_factories=[DecoderFactory()])
        factory = DecoderFactory()
        decoders = {}
        if stream:
            messages = reader.iter_messages(log_time_order=False)
        else:
            summary = reader.get_summary()
            if summary is None:
                print("error: no summary", file=sys.stderr)
                return 2
            messages = reader.iter_messages()
        try:
            items = list(read_all(messages))
        except EndOfFile:
            # An unfinished file ends inside a record: what came before it counts.
            out["truncated"] = True
            items = partial
        for schema, channel, message in items:
            out["schemas"][schema.name] = schema.encoding
            out["channels"][channel.topic] = {
                "message_encoding": channel.message_encoding,
                "schema": schema.name,
            }
            out["counts"][channel.topic] = out["counts"].get(channel.topic, 0) + 1
            if channel.topic in ("/particles", "/conformation"):
                decoder = decoders.get(schema.id)
                if decoder is None:
                    decoder = factory.decoder_for(channel.message_encoding, schema)
                    decoders[schema.id] = decoder
                cloud = decoder(message.data)
            if channel.topic == "/conformation":
                out["conformation"].append(conformation(message, cloud))
            elif channel.topic == "/particles":
                names = [field.name for field in cloud.fields]
                offsets = {field.name: field.offset for field in cloud.fields}
                types = {field.name: field.type for field in cloud.fields}
                stride = cloud.point_stride
                data = cloud.data
                count = len(data) // stride
                positions = []
                for i in range(count):
                    base = i * stride
                    positions.append(
                        [struct.unpack_from("<f", data, base + offsets[axis])[0] for axis in "xyz"]
                    )
                out["frames"].append(
                    {
                        "log_time": message.log_time,
                        "sequence": message.sequence,
                        "timestamp_ns": cloud.timestamp.seconds * 1_000_000_000 + cloud.timestamp.nanos,
                        "frame_id": cloud.frame_id,
                        "fields": names,
                        "float32": all(t == 7 for t in types.values()),
                        "stride": stride,
                        "points": count,
                        "positions": positions,
                    }
                )
            elif channel.topic == "/stats":
                out["stats"].append(json.loads(message.data)["step"])
        if not stream:
            for record in reader.iter_metadata():
                out["metadata"][record.name] = dict(record.metadata)
    json.dump(out, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
