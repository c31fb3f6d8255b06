"""``rollerctl record``: every key of a running system, as ROS 2 messages in one MCAP file.

Usage::

    rollerctl record --out run.mcap [--duration S] [--namespace /rollerctl]
        [--connect tcp/127.0.0.1:PORT] [--prefix rollerctl/hand0]

Subscribes ``{prefix}/**`` and writes each sample as the ROS 2 message(s) of
:mod:`rollerctl.ros.mapping` (CDR, ``ros2msg`` schemas, MCAP profile ``ros2``): the topics
``rollerctl ros`` publishes, plus the commands and the sim's ground truth; a key the table
does not name goes to its own topic as ``std_msgs/String`` (the JSON text). The URDF is
written once on ``/robot_description``. Foxglove opens the file; so does ``ros2 bag info``
/ ``ros2 bag play`` with the MCAP storage plugin. Written with ``mcap`` (zstd chunks),
messages encoded with rosbags; log time is when the writer takes the sample from Zenoh's
channel (polled every 5 ms), publish time the same; the message headers carry the stamps.

A progress line (seconds, messages, topics, size) is refreshed every second on stderr. The
recording stops after ``--duration`` or on Ctrl-C / SIGTERM, and the file is always
finished (summary and footer written) and closed.

Exit codes: 0 recorded, 1 nothing received, 2 invalid arguments.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path
from typing import IO, Any

import msgspec
import zenoh

from rollerctl import messages as m
from rollerctl.arguments import Parser, output_file
from rollerctl.exceptions import MissingOptionalDependency, ValidationError
from rollerctl.ros import mapping, types
from rollerctl.ros import rmw_zenoh as rz
from rollerctl.transport import (
    Keys,
    NetworkPolicyError,
    add_zenoh_arguments,
    config_from_args,
    open_session,
)
from rollerctl.urdf import generate as generate_urdf

__all__ = [
    "CHANNEL_CAPACITY",
    "DEFAULT_TIME",
    "POLL_PERIOD_S",
    "PROGRESS_PERIOD_S",
    "McapRecorder",
    "build_parser",
    "main",
    "offered_qos_profiles",
]

try:
    from mcap.writer import CompressionType, Writer
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2.metadata import dump_qos_v8
except ImportError as error:  # pragma: no cover - the ros extra installs it
    raise MissingOptionalDependency(
        "rollerctl record needs mcap: pip install 'rollerctl[ros]'"
    ) from error

PROGRESS_PERIOD_S = 1.0  # [s]
DEFAULT_TIME = QosTime(sec=0, nsec=0)  # rmw's "default" deadline, lifespan, lease
POLL_PERIOD_S = 0.005  # [s] the writer loop empties the channel this often
CHANNEL_CAPACITY = 100_000  # samples queued by Zenoh for the writer (minutes of backlog)


def build_parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    parser = Parser(
        prog="rollerctl record",
        description="Record every key of a running system as ROS 2 messages in MCAP.",
    )
    parser.add_argument("--out", required=True, type=output_file, help="MCAP file to write")
    parser.add_argument(
        "--duration", type=float, default=None, metavar="S", help="seconds (default: until Ctrl-C)"
    )
    parser.add_argument(
        "--namespace", default="/rollerctl", help="ROS namespace of relative topics"
    )
    return add_zenoh_arguments(parser)


def offered_qos_profiles(qos: rz.QoS) -> str:
    """A channel's ``offered_qos_profiles`` (required by the MCAP ``ros2`` profile).

    The YAML list that ``ros2 bag`` writes, numeric enums (rosbag2 metadata version 8),
    dumped by rosbags.
    """
    profile = Qos(
        history=QosHistory(qos.history),
        depth=qos.depth,
        reliability=QosReliability(qos.reliability),
        durability=QosDurability(qos.durability),
        deadline=DEFAULT_TIME,
        lifespan=DEFAULT_TIME,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=DEFAULT_TIME,
        avoid_ros_namespace_conventions=False,
    )
    return str(dump_qos_v8([profile]))


class McapRecorder:
    """ROS 2 messages into an MCAP file: one schema per type, one channel per topic.

    Args:
        stream: A binary file open for writing (closed by the caller).
        namespace: The namespace relative topic names resolve in.
        metadata: Written as the file's ``rollerctl`` metadata record.
    """

    def __init__(self, stream: IO[bytes], namespace: str, metadata: dict[str, str]) -> None:
        self.namespace = namespace
        self._writer = Writer(stream, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="rollerctl")
        self._writer.add_metadata("rollerctl", metadata)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self.counts: dict[str, int] = {}
        self.bytes = 0

    def _channel(self, topic: str, type_name: str) -> int:
        entry = self._channels.get(topic)
        if entry is None:
            schema = self._schemas.get(type_name)
            if schema is None:
                schema = self._writer.register_schema(
                    name=type_name, encoding="ros2msg", data=types.msgdef(type_name).encode()
                )
                self._schemas[type_name] = schema
            metadata = {"offered_qos_profiles": offered_qos_profiles(mapping.qos_of(topic))}
            channel = self._writer.register_channel(topic, "cdr", schema, metadata)
            entry = self._channels[topic] = (channel, type_name)
        elif entry[1] != type_name:
            raise ValueError(f"topic {topic} is {entry[1]}, not {type_name}")
        return entry[0]

    def write(self, topic: str, type_name: str, msg: Any, log_time_ns: int) -> None:
        """Append one message (``topic`` relative to the namespace unless absolute)."""
        name = rz.fully_qualified(self.namespace, topic)
        channel = self._channel(name, type_name)
        data = types.encode(msg, type_name)
        count = self.counts[name] = self.counts.get(name, 0) + 1
        self._writer.add_message(channel, log_time_ns, data, log_time_ns, count)
        self.bytes += len(data)

    def finish(self) -> None:
        """Write the summary and footer (the stream stays open)."""
        self._writer.finish()


def _write_sample(
    recorder: McapRecorder,
    keys: Keys,
    key: str,
    payload: bytes,
    t_ns: int,
    rejects: m.RejectCounter,
) -> None:
    suffix = key[len(keys.prefix) + 1 :]
    route = mapping.route_for(suffix)
    if route is None:
        text = types.TYPES[types.STRING](data=payload.decode("utf-8", errors="replace"))
        recorder.write(mapping.fallback_topic(suffix), types.STRING, text, t_ns)
        return
    try:
        msg: msgspec.Struct = m.decode(route.msg_type, payload)
    except ValidationError as error:
        rejects.reject_error(error, key)
        return
    for (topic, type_name), ros_msg in zip(route.topics, route.to_ros(msg), strict=True):
        recorder.write(topic, type_name, ros_msg, t_ns)


def _progress(out: Path, start: float, recorder: McapRecorder, final: bool = False) -> None:
    n = sum(recorder.counts.values())
    line = (
        f"\rrecording {out}: {time.monotonic() - start:6.1f} s, {n} messages on "
        f"{len(recorder.counts)} topics, {recorder.bytes / 1e6:.1f} MB"
    )
    print(line, end="\n" if final else "", file=sys.stderr, flush=True)


def _error(text: str) -> None:
    print(f"rollerctl record: error: {text}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rollerctl record``."""
    args = build_parser().parse_args(argv)
    if args.duration is not None and not 0.0 < args.duration <= 86400.0:
        _error(f"--duration must be in (0, 86400] s, got {args.duration:g}")
        return 2
    try:
        keys = Keys(args.prefix)
        rz.check_namespace(args.namespace)
        config = config_from_args(args)
    except (NetworkPolicyError, rz.RosNameError, ValueError) as error:
        _error(str(error))
        return 2
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    metadata = {"prefix": keys.prefix, "namespace": args.namespace, "start": f"{time.time():.3f}"}
    try:
        with open(args.out, "wb") as stream, open_session(config) as session:
            recorder = McapRecorder(stream, args.namespace, metadata)
            try:
                rejects = _record(session, recorder, keys, args, stop)
            finally:
                recorder.finish()
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    for topic, count in sorted(recorder.counts.items()):
        print(f"  {topic}: {count}")
    if rejects.total:
        print(f"  rejected (not written): {rejects.counts()}")
    return 0 if sum(recorder.counts.values()) > 1 else 1


def _record(
    session: zenoh.Session,
    recorder: McapRecorder,
    keys: Keys,
    args: argparse.Namespace,
    stop: threading.Event,
) -> m.RejectCounter:
    """Write the URDF, then every sample of ``{prefix}/**`` until the duration or ``stop``."""
    urdf = types.TYPES[types.STRING](data=generate_urdf())
    recorder.write(mapping.ROBOT_DESCRIPTION, types.STRING, urdf, time.time_ns())
    rejects = m.RejectCounter()
    # a channel, not a callback: the Zenoh thread queues without taking the GIL per sample
    subscriber = session.declare_subscriber(
        f"{keys.prefix}/**", zenoh.handlers.FifoChannel(CHANNEL_CAPACITY)
    )
    start = time.monotonic()
    end = start + args.duration if args.duration is not None else float("inf")
    next_progress = start

    def drain() -> None:
        while (sample := subscriber.try_recv()) is not None:
            if sample.kind == zenoh.SampleKind.PUT:
                payload, now_ns = sample.payload.to_bytes(), time.time_ns()
                _write_sample(recorder, keys, str(sample.key_expr), payload, now_ns, rejects)

    try:
        while not stop.is_set() and time.monotonic() < end:
            drain()
            if time.monotonic() >= next_progress:
                _progress(args.out, start, recorder)
                next_progress += PROGRESS_PERIOD_S
            stop.wait(POLL_PERIOD_S)
        drain()  # what arrived before the stop
    finally:
        subscriber.undeclare()
    _progress(args.out, start, recorder, final=True)
    return rejects


if __name__ == "__main__":
    raise SystemExit(main())
