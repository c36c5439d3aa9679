#!/usr/bin/env python3
"""Publish a point cloud read from a PLY file to Engram over iceoryx2, zero-copy.

An external vision process (a camera driver, a segmentation node) does what this
script does: it writes the cloud straight into shared memory on the service
`engram/vision/cloud` and waits for Engram's answer on `engram/similarity/nearest`:
the part is registered in the semantic memory and its nearest known part is named.

    pip install iceoryx2==0.10.0
    engram actor similarity &            # or: engram life --vision
    python3 examples/vision_publisher.py --ply part.ply --name my-part

The payload layout mirrors `actors/bus/src/payload.rs`; the type names must match
the Rust side's, or iceoryx2 refuses to connect the two.
"""

import argparse
import ctypes
import json
import struct
import sys
import time

import iceoryx2 as iox2

NAME_BYTES = 64
TEXT_BYTES = 124


class Point(ctypes.Structure):
    """engram::Point — x, y, z as f32."""

    _fields_ = [("x", ctypes.c_float), ("y", ctypes.c_float), ("z", ctypes.c_float)]

    @staticmethod
    def type_name() -> str:
        return "engram::Point"


class CloudHeader(ctypes.Structure):
    """engram::CloudHeader — frame, declared point count, object name."""

    _fields_ = [
        ("frame", ctypes.c_uint64),
        ("points", ctypes.c_uint32),
        ("name_len", ctypes.c_uint32),
        ("name", ctypes.c_uint8 * NAME_BYTES),
    ]

    @staticmethod
    def type_name() -> str:
        return "engram::CloudHeader"


class Text(ctypes.Structure):
    """engram::Text — a short UTF-8 string."""

    _fields_ = [("len", ctypes.c_uint32), ("bytes", ctypes.c_uint8 * TEXT_BYTES)]

    @staticmethod
    def type_name() -> str:
        return "engram::Text"

    def get(self) -> str:
        n = min(self.len, TEXT_BYTES)
        return bytes(self.bytes[:n]).decode("utf-8", errors="replace")


class NearestAnswer(ctypes.Structure):
    """engram::NearestAnswer — what Engram made of a cloud."""

    _fields_ = [
        ("frame", ctypes.c_uint64),
        ("registered_seq", ctypes.c_uint64),
        ("distance", ctypes.c_float),
        ("status", ctypes.c_uint32),
        ("object", Text),
        ("nearest", Text),
        ("reason", Text),
    ]

    @staticmethod
    def type_name() -> str:
        return "engram::NearestAnswer"


def read_ply(path: str) -> list:
    """The vertices of an ASCII or binary little-endian PLY file (x, y, z first)."""
    with open(path, "rb") as f:
        if f.readline().strip() != b"ply":
            raise ValueError(f"{path}: not a PLY file")
        fmt, count, props, in_vertex = None, 0, [], False
        while True:
            line = f.readline()
            if not line:
                raise ValueError(f"{path}: header has no end_header")
            words = line.decode("ascii", errors="replace").split()
            if not words:
                continue
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                in_vertex = words[1] == "vertex"
                if in_vertex:
                    count = int(words[2])
            elif words[0] == "property" and in_vertex:
                props.append(words[1])
            elif words[0] == "end_header":
                break
        sizes = {"float": 4, "float32": 4, "double": 8, "float64": 8, "uchar": 1,
                 "uint8": 1, "char": 1, "int8": 1, "short": 2, "ushort": 2, "int": 4,
                 "uint": 4, "int32": 4, "uint32": 4}
        codes = {"float": "f", "float32": "f", "double": "d", "float64": "d",
                 "uchar": "B", "uint8": "B", "char": "b", "int8": "b", "short": "h",
                 "ushort": "H", "int": "i", "uint": "I", "int32": "i", "uint32": "I"}
        points = []
        if fmt == "ascii":
            for _ in range(count):
                v = f.readline().split()
                points.append((float(v[0]), float(v[1]), float(v[2])))
        elif fmt == "binary_little_endian":
            layout = "<" + "".join(codes[p] for p in props)
            size = sum(sizes[p] for p in props)
            for _ in range(count):
                v = struct.unpack(layout, f.read(size))
                points.append((float(v[0]), float(v[1]), float(v[2])))
        else:
            raise ValueError(f"{path}: unsupported PLY format {fmt}")
        return points


PORTS_MAX = 16  # as actors/bus/src/domain.rs: services created here admit as many ports
NODES_MAX = 64


def node(domain: str):
    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(f"iox2_{domain}_")
    ps = config.defaults.publish_subscribe
    ps.max_publishers = PORTS_MAX
    ps.max_subscribers = PORTS_MAX
    ps.max_nodes = NODES_MAX
    ev = config.defaults.event
    ev.max_notifiers = PORTS_MAX
    ev.max_listeners = PORTS_MAX
    ev.max_nodes = NODES_MAX
    return (
        iox2.NodeBuilder.new()
        .config(config)
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ply", required=True, help="the cloud, as a PLY file")
    ap.add_argument("--name", required=True, help="the object's name")
    ap.add_argument("--domain", default="engram", help="Engram's bus domain")
    ap.add_argument("--timeout", type=float, default=20.0, help="seconds to wait")
    args = ap.parse_args()

    points = read_ply(args.ply)
    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    n = node(args.domain)

    clouds = (
        n.service_builder(iox2.ServiceName.new("engram/vision/cloud"))
        .publish_subscribe(iox2.Slice[Point])
        .user_header(CloudHeader)
        .open_or_create()
    )
    publisher = (
        clouds.publisher_builder()
        .initial_max_slice_len(max(1, len(points)))
        .allocation_strategy(iox2.AllocationStrategy.PowerOfTwo)
        .create()
    )
    answers = (
        n.service_builder(iox2.ServiceName.new("engram/similarity/nearest"))
        .publish_subscribe(NearestAnswer)
        .subscriber_max_buffer_size(16)
        .open_or_create()
        .subscriber_builder()
        .create()
    )
    wake = (
        n.service_builder(iox2.ServiceName.new("engram/vision/cloud/wake"))
        .event()
        .open_or_create()
        .notifier_builder()
        .create()
    )

    frame = time.time_ns() // 1000
    name = args.name.encode("utf-8")[:NAME_BYTES]
    deadline = time.monotonic() + args.timeout
    delivered = 0
    while delivered == 0:
        # Written once, straight into shared memory.
        sample = publisher.loan_slice_uninit(len(points))
        header = sample.user_header().contents
        header.frame = frame
        header.points = len(points)
        header.name_len = len(name)
        ctypes.memmove(header.name, name, len(name))
        coords = (ctypes.c_float * (3 * len(points))).from_address(sample.payload().as_ptr())
        coords[:] = [c for p in points for c in p]
        delivered = sample.assume_init().send()
        wake.notify()
        if delivered == 0:
            if time.monotonic() > deadline:
                print("nobody subscribes to engram/vision/cloud", file=sys.stderr)
                return 2
            time.sleep(0.05)

    while time.monotonic() < deadline:
        sample = answers.receive()
        if sample is None:
            time.sleep(0.01)
            continue
        a = sample.payload().contents
        if a.frame != frame:
            continue
        result = {
            "frame": frame,
            "accepted": a.status == 0,
            "object": a.object.get(),
            "nearest": a.nearest.get(),
            "distance": a.distance,
            "registered_seq": a.registered_seq,
            "reason": a.reason.get(),
        }
        print(json.dumps(result))
        return 0 if a.status == 0 else 1
    print(f"no answer to frame {frame} within {args.timeout} s", file=sys.stderr)
    return 3


if __name__ == "__main__":
    sys.exit(main())
