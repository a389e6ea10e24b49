# Generated from the Rust payload types by `asv_ipc::layout::python_module`; do not edit.
# `cargo test -p asv-ipc` fails when this file and the Rust types disagree; regenerate
# it with `ASV_WRITE_PYTHON_SAMPLES=1 cargo test -p asv-ipc python_samples`.
"""The ASV loop's iceoryx2 payloads as ctypes structures, byte for byte the Rust ones."""

import ctypes

PAYLOAD_VERSION = 7
# The service attribute that carries it.
VERSION_KEY = "asv.payload_version"


class ControllerName(ctypes.Structure):
    TYPE_NAME = "asv::ControllerName"
    SIZE = 32
    ALIGN = 1
    OFFSETS = {"bytes": 0}
    _fields_ = [
        ("bytes", ctypes.c_uint8 * 32),
    ]

    @classmethod
    def type_name(cls):
        return cls.TYPE_NAME


class HandoverState(ctypes.Structure):
    TYPE_NAME = "asv::HandoverState"
    SIZE = 256
    ALIGN = 4
    OFFSETS = {"layout": 0, "version": 4, "len": 8, "_pad": 12, "bytes": 16}
    _fields_ = [
        ("layout", ctypes.c_uint32),
        ("version", ctypes.c_uint32),
        ("len", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("bytes", ctypes.c_uint8 * 240),
    ]

    @classmethod
    def type_name(cls):
        return cls.TYPE_NAME


class StateSample(ctypes.Structure):
    TYPE_NAME = "asv::StateSample"
    SIZE = 80
    ALIGN = 8
    OFFSETS = {"k": 0, "eta": 8, "nu": 32, "t_wake_ns": 56, "t_publish_ns": 64, "flags": 72, "active_epoch": 76}
    FLAG_FINAL = 1
    FLAG_SKIPPED = 2
    _fields_ = [
        ("k", ctypes.c_uint64),
        ("eta", ctypes.c_double * 3),
        ("nu", ctypes.c_double * 3),
        ("t_wake_ns", ctypes.c_uint64),
        ("t_publish_ns", ctypes.c_uint64),
        ("flags", ctypes.c_uint32),
        ("active_epoch", ctypes.c_uint32),
    ]

    @classmethod
    def type_name(cls):
        return cls.TYPE_NAME


class ReferenceSample(ctypes.Structure):
    TYPE_NAME = "asv::ReferenceSample"
    SIZE = 88
    ALIGN = 8
    OFFSETS = {"k": 0, "eta_ref": 8, "eta_ref_dot": 32, "eta_ref_ddot": 56, "t_publish_ns": 80}
    _fields_ = [
        ("k", ctypes.c_uint64),
        ("eta_ref", ctypes.c_double * 3),
        ("eta_ref_dot", ctypes.c_double * 3),
        ("eta_ref_ddot", ctypes.c_double * 3),
        ("t_publish_ns", ctypes.c_uint64),
    ]

    @classmethod
    def type_name(cls):
        return cls.TYPE_NAME


class CommandSample(ctypes.Structure):
    TYPE_NAME = "asv::CommandSample"
    SIZE = 416
    ALIGN = 8
    OFFSETS = {"k": 0, "epoch": 8, "_pad": 12, "name": 16, "tau": 48, "gains": 72, "handover": 144, "t_receive_ns": 400, "t_publish_ns": 408}
    _fields_ = [
        ("k", ctypes.c_uint64),
        ("epoch", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("name", ControllerName),
        ("tau", ctypes.c_double * 3),
        ("gains", ctypes.c_double * 9),
        ("handover", HandoverState),
        ("t_receive_ns", ctypes.c_uint64),
        ("t_publish_ns", ctypes.c_uint64),
    ]

    @classmethod
    def type_name(cls):
        return cls.TYPE_NAME


class AppliedSample(ctypes.Structure):
    TYPE_NAME = "asv::AppliedSample"
    SIZE = 328
    ALIGN = 8
    OFFSETS = {"k": 0, "epoch": 8, "status": 12, "tau": 16, "t_wake_ns": 40, "t_state_publish_ns": 48, "t_command_ns": 56, "source_k": 64, "handover": 72}
    NO_SOURCE = 18446744073709551615
    STATUS_APPLIED = 0
    STATUS_FAILSAFE_DEADLINE_MISS = 1
    STATUS_FAILSAFE_REJECTED = 2
    STATUS_SKIPPED = 3
    _fields_ = [
        ("k", ctypes.c_uint64),
        ("epoch", ctypes.c_uint32),
        ("status", ctypes.c_uint32),
        ("tau", ctypes.c_double * 3),
        ("t_wake_ns", ctypes.c_uint64),
        ("t_state_publish_ns", ctypes.c_uint64),
        ("t_command_ns", ctypes.c_uint64),
        ("source_k", ctypes.c_uint64),
        ("handover", HandoverState),
    ]

    @classmethod
    def type_name(cls):
        return cls.TYPE_NAME


class RecorderProgress(ctypes.Structure):
    TYPE_NAME = "asv::RecorderProgress"
    SIZE = 8
    ALIGN = 8
    OFFSETS = {"applied_done": 0}
    _fields_ = [
        ("applied_done", ctypes.c_uint64),
    ]

    @classmethod
    def type_name(cls):
        return cls.TYPE_NAME


class ControlSample(ctypes.Structure):
    TYPE_NAME = "asv::ControlSample"
    SIZE = 24
    ALIGN = 8
    OFFSETS = {"kind": 0, "epoch": 4, "arg": 8, "tick": 16}
    START = 1
    STOP = 2
    ACTIVATE_EPOCH = 3
    _fields_ = [
        ("kind", ctypes.c_uint32),
        ("epoch", ctypes.c_uint32),
        ("arg", ctypes.c_uint64),
        ("tick", ctypes.c_uint64),
    ]

    @classmethod
    def type_name(cls):
        return cls.TYPE_NAME


class SwapRequest(ctypes.Structure):
    TYPE_NAME = "asv::SwapRequest"
    SIZE = 536
    ALIGN = 8
    OFFSETS = {"id": 0, "kind": 8, "bin_len": 12, "scenario_len": 16, "mode": 20, "bin": 24, "scenario": 280}
    _fields_ = [
        ("id", ctypes.c_uint64),
        ("kind", ctypes.c_uint32),
        ("bin_len", ctypes.c_uint32),
        ("scenario_len", ctypes.c_uint32),
        ("mode", ctypes.c_uint32),
        ("bin", ctypes.c_uint8 * 256),
        ("scenario", ctypes.c_uint8 * 256),
    ]

    @classmethod
    def type_name(cls):
        return cls.TYPE_NAME


class SwapReply(ctypes.Structure):
    TYPE_NAME = "asv::SwapReply"
    SIZE = 152
    ALIGN = 8
    OFFSETS = {"id": 0, "status": 8, "epoch": 12, "tick": 16, "message_len": 24, "_pad": 28, "message": 32}
    _fields_ = [
        ("id", ctypes.c_uint64),
        ("status", ctypes.c_uint32),
        ("epoch", ctypes.c_uint32),
        ("tick", ctypes.c_uint64),
        ("message_len", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("message", ctypes.c_uint8 * 120),
    ]

    @classmethod
    def type_name(cls):
        return cls.TYPE_NAME


class ReadySample(ctypes.Structure):
    TYPE_NAME = "asv::ReadySample"
    SIZE = 72
    ALIGN = 8
    OFFSETS = {"process": 0, "epoch": 4, "pid": 8, "name": 12, "_pad": 44, "t_join_ns": 48, "t_node_ns": 56, "t_ports_ns": 64}
    PLANT = 0
    CONTROLLER = 1
    REFERENCE = 2
    BRIDGE = 3
    _fields_ = [
        ("process", ctypes.c_uint32),
        ("epoch", ctypes.c_uint32),
        ("pid", ctypes.c_uint32),
        ("name", ControllerName),
        ("_pad", ctypes.c_uint32),
        ("t_join_ns", ctypes.c_uint64),
        ("t_node_ns", ctypes.c_uint64),
        ("t_ports_ns", ctypes.c_uint64),
    ]

    @classmethod
    def type_name(cls):
        return cls.TYPE_NAME


PAYLOADS = [ControllerName, HandoverState, StateSample, ReferenceSample, CommandSample, AppliedSample, RecorderProgress, ControlSample, SwapRequest, SwapReply, ReadySample]


class ServiceSpec:
    """One publish-subscribe service and its paired event service, with the QoS every
    process opens it with (`asv_ipc::spec`)."""

    __slots__ = ("name", "event_name", "subscriber_max_buffer_size", "default_buffer_size",
                 "history_size", "max_publishers", "max_subscribers", "max_nodes")

    def __init__(self, **kw):
        for k in self.__slots__:
            setattr(self, k, kw[k])

    def __repr__(self):
        return f"ServiceSpec({self.name!r})"


STATE = ServiceSpec(
    name="asv/state",
    event_name="asv/state/event",
    subscriber_max_buffer_size=4096,
    default_buffer_size=64,
    history_size=1,
    max_publishers=2,
    max_subscribers=12,
    max_nodes=64,
)

REFERENCE = ServiceSpec(
    name="asv/reference",
    event_name="asv/reference/event",
    subscriber_max_buffer_size=4096,
    default_buffer_size=64,
    history_size=1024,
    max_publishers=2,
    max_subscribers=12,
    max_nodes=64,
)

COMMAND = ServiceSpec(
    name="asv/command",
    event_name="asv/command/event",
    subscriber_max_buffer_size=4096,
    default_buffer_size=64,
    history_size=1,
    max_publishers=8,
    max_subscribers=12,
    max_nodes=64,
)

APPLIED = ServiceSpec(
    name="asv/applied",
    event_name="asv/applied/event",
    subscriber_max_buffer_size=4096,
    default_buffer_size=64,
    history_size=1,
    max_publishers=2,
    max_subscribers=12,
    max_nodes=64,
)

CONTROL = ServiceSpec(
    name="asv/control",
    event_name="asv/control/event",
    subscriber_max_buffer_size=256,
    default_buffer_size=64,
    history_size=16,
    max_publishers=2,
    max_subscribers=16,
    max_nodes=64,
)

READY = ServiceSpec(
    name="asv/ready",
    event_name="asv/ready/event",
    subscriber_max_buffer_size=256,
    default_buffer_size=256,
    history_size=0,
    max_publishers=32,
    max_subscribers=4,
    max_nodes=64,
)

SWAP_REQUEST = ServiceSpec(
    name="asv/swap-request",
    event_name="asv/swap-request/event",
    subscriber_max_buffer_size=16,
    default_buffer_size=16,
    history_size=0,
    max_publishers=8,
    max_subscribers=2,
    max_nodes=64,
)

SWAP_REPLY = ServiceSpec(
    name="asv/swap-reply",
    event_name="asv/swap-reply/event",
    subscriber_max_buffer_size=16,
    default_buffer_size=16,
    history_size=0,
    max_publishers=2,
    max_subscribers=16,
    max_nodes=64,
)

RECORDER = ServiceSpec(
    name="asv/recorder",
    event_name="asv/recorder/event",
    subscriber_max_buffer_size=4,
    default_buffer_size=4,
    history_size=1,
    max_publishers=2,
    max_subscribers=4,
    max_nodes=64,
)

# References a late subscriber asks for (the generator runs ahead of the plant).
REFERENCE_HISTORY = 1024
