# Generated from the Rust payload types by `asv_ipc::layout::python_module`; do not edit.
# `cargo test -p asv-ipc` fails when this file and the Rust types disagree; regenerate
# it with `ASV_WRITE_PYTHON_SAMPLES=1 cargo test -p asv-ipc python_samples`.
"""The ASV loop's iceoryx2 payloads as ctypes structures, byte for byte the Rust ones."""

import ctypes

PAYLOAD_VERSION = 6


class ControllerName(ctypes.Structure):
    TYPE_NAME = "asv::ControllerName"
    SIZE = 32
    ALIGN = 1
    OFFSETS = {"bytes": 0}
    _fields_ = [
        ("bytes", ctypes.c_uint8 * 32),
    ]


class HandoverState(ctypes.Structure):
    TYPE_NAME = "asv::HandoverState"
    SIZE = 104
    ALIGN = 8
    OFFSETS = {"integral": 0, "derivative_filtered": 24, "previous_error": 48, "has_previous": 72, "_pad": 76, "bias": 80}
    _fields_ = [
        ("integral", ctypes.c_double * 3),
        ("derivative_filtered", ctypes.c_double * 3),
        ("previous_error", ctypes.c_double * 3),
        ("has_previous", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("bias", ctypes.c_double * 3),
    ]


class StateSample(ctypes.Structure):
    TYPE_NAME = "asv::StateSample"
    SIZE = 80
    ALIGN = 8
    OFFSETS = {"k": 0, "eta": 8, "nu": 32, "t_wake_ns": 56, "t_publish_ns": 64, "flags": 72, "active_epoch": 76}
    _fields_ = [
        ("k", ctypes.c_uint64),
        ("eta", ctypes.c_double * 3),
        ("nu", ctypes.c_double * 3),
        ("t_wake_ns", ctypes.c_uint64),
        ("t_publish_ns", ctypes.c_uint64),
        ("flags", ctypes.c_uint32),
        ("active_epoch", ctypes.c_uint32),
    ]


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


class CommandSample(ctypes.Structure):
    TYPE_NAME = "asv::CommandSample"
    SIZE = 264
    ALIGN = 8
    OFFSETS = {"k": 0, "epoch": 8, "_pad": 12, "name": 16, "tau": 48, "gains": 72, "handover": 144, "t_receive_ns": 248, "t_publish_ns": 256}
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


class AppliedSample(ctypes.Structure):
    TYPE_NAME = "asv::AppliedSample"
    SIZE = 176
    ALIGN = 8
    OFFSETS = {"k": 0, "epoch": 8, "status": 12, "tau": 16, "t_wake_ns": 40, "t_state_publish_ns": 48, "t_command_ns": 56, "source_k": 64, "handover": 72}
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


class RecorderProgress(ctypes.Structure):
    TYPE_NAME = "asv::RecorderProgress"
    SIZE = 8
    ALIGN = 8
    OFFSETS = {"applied_done": 0}
    _fields_ = [
        ("applied_done", ctypes.c_uint64),
    ]


class ControlSample(ctypes.Structure):
    TYPE_NAME = "asv::ControlSample"
    SIZE = 24
    ALIGN = 8
    OFFSETS = {"kind": 0, "epoch": 4, "arg": 8, "tick": 16}
    _fields_ = [
        ("kind", ctypes.c_uint32),
        ("epoch", ctypes.c_uint32),
        ("arg", ctypes.c_uint64),
        ("tick", ctypes.c_uint64),
    ]


class SwapRequest(ctypes.Structure):
    TYPE_NAME = "asv::SwapRequest"
    SIZE = 536
    ALIGN = 8
    OFFSETS = {"id": 0, "kind": 8, "bin_len": 12, "scenario_len": 16, "_pad": 20, "bin": 24, "scenario": 280}
    _fields_ = [
        ("id", ctypes.c_uint64),
        ("kind", ctypes.c_uint32),
        ("bin_len", ctypes.c_uint32),
        ("scenario_len", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("bin", ctypes.c_uint8 * 256),
        ("scenario", ctypes.c_uint8 * 256),
    ]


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


class ReadySample(ctypes.Structure):
    TYPE_NAME = "asv::ReadySample"
    SIZE = 72
    ALIGN = 8
    OFFSETS = {"process": 0, "epoch": 4, "pid": 8, "name": 12, "_pad": 44, "t_join_ns": 48, "t_node_ns": 56, "t_ports_ns": 64}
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


PAYLOADS = [ControllerName, HandoverState, StateSample, ReferenceSample, CommandSample, AppliedSample, RecorderProgress, ControlSample, SwapRequest, SwapReply, ReadySample]
