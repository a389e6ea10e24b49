//! The payloads' memory layout as data — every field's name, offset, element type and count —
//! measured from the Rust types themselves (`offset_of!`, `size_of`), and the Python `ctypes`
//! module generated from it (`python/asv_node/samples.py`), so that a controller in another
//! language maps the same bytes. A test keeps the committed module equal to the generated one.

use crate::samples::*;

/// A field's element type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Element {
    /// `u8`.
    U8,
    /// `u32`.
    U32,
    /// `u64`.
    U64,
    /// `f64`.
    F64,
    /// Another payload, by its Rust name.
    Struct(&'static str),
}

/// One field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// Its name.
    pub name: &'static str,
    /// Its offset in the struct, bytes.
    pub offset: usize,
    /// Its size, bytes.
    pub size: usize,
    /// Its element type.
    pub element: Element,
    /// Elements (1 for a scalar).
    pub count: usize,
}

/// One payload type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    /// The Rust type's name.
    pub rust_name: &'static str,
    /// Its iceoryx2 type name.
    pub type_name: &'static str,
    /// `size_of`.
    pub size: usize,
    /// `align_of`.
    pub align: usize,
    /// Its fields in declaration order.
    pub fields: Vec<Field>,
}

/// The size of field `f` of a value, without one.
macro_rules! field_size {
    ($t:ty, $f:ident) => {{
        fn size<T>(_: *const T) -> usize {
            std::mem::size_of::<T>()
        }
        let v = std::mem::MaybeUninit::<$t>::uninit();
        // SAFETY: only the field's address is taken (addr_of!, no read); the memory stays
        // uninitialised and is never dereferenced.
        size(unsafe { std::ptr::addr_of!((*v.as_ptr()).$f) })
    }};
}

macro_rules! layout {
    ($t:ident, $type_name:literal, { $($f:ident : $e:expr, $n:expr);* $(;)? }) => {
        Layout {
            rust_name: stringify!($t),
            type_name: $type_name,
            size: std::mem::size_of::<$t>(),
            align: std::mem::align_of::<$t>(),
            fields: vec![$(Field {
                name: stringify!($f),
                offset: std::mem::offset_of!($t, $f),
                size: field_size!($t, $f),
                element: $e,
                count: $n,
            }),*],
        }
    };
}

use Element::*;

/// Every payload, dependencies first.
pub fn layouts() -> Vec<Layout> {
    vec![
        layout!(ControllerName, "asv::ControllerName", { bytes: U8, ControllerName::CAPACITY }),
        layout!(HandoverState, "asv::HandoverState", {
            layout: U32, 1; version: U32, 1; len: U32, 1; _pad: U32, 1;
            bytes: U8, HandoverState::CAPACITY
        }),
        layout!(StateSample, "asv::StateSample", {
            k: U64, 1; eta: F64, 3; nu: F64, 3; t_wake_ns: U64, 1; t_publish_ns: U64, 1;
            flags: U32, 1; active_epoch: U32, 1
        }),
        layout!(ReferenceSample, "asv::ReferenceSample", {
            k: U64, 1; eta_ref: F64, 3; eta_ref_dot: F64, 3; eta_ref_ddot: F64, 3;
            t_publish_ns: U64, 1
        }),
        layout!(CommandSample, "asv::CommandSample", {
            k: U64, 1; epoch: U32, 1; _pad: U32, 1; name: Struct("ControllerName"), 1;
            tau: F64, 3; gains: F64, 9; handover: Struct("HandoverState"), 1;
            t_receive_ns: U64, 1; t_publish_ns: U64, 1
        }),
        layout!(AppliedSample, "asv::AppliedSample", {
            k: U64, 1; epoch: U32, 1; status: U32, 1; tau: F64, 3; t_wake_ns: U64, 1;
            t_state_publish_ns: U64, 1; t_command_ns: U64, 1; source_k: U64, 1;
            handover: Struct("HandoverState"), 1
        }),
        layout!(RecorderProgress, "asv::RecorderProgress", { applied_done: U64, 1 }),
        layout!(ControlSample, "asv::ControlSample", {
            kind: U32, 1; epoch: U32, 1; arg: U64, 1; tick: U64, 1
        }),
        layout!(SwapRequest, "asv::SwapRequest", {
            id: U64, 1; kind: U32, 1; bin_len: U32, 1; scenario_len: U32, 1; mode: U32, 1;
            bin: U8, SWAP_TEXT_LEN; scenario: U8, SWAP_TEXT_LEN
        }),
        layout!(SwapReply, "asv::SwapReply", {
            id: U64, 1; status: U32, 1; epoch: U32, 1; tick: U64, 1; message_len: U32, 1;
            _pad: U32, 1; message: U8, 120
        }),
        layout!(ReadySample, "asv::ReadySample", {
            process: U32, 1; epoch: U32, 1; pid: U32, 1; name: Struct("ControllerName"), 1;
            _pad: U32, 1; t_join_ns: U64, 1; t_node_ns: U64, 1; t_ports_ns: U64, 1
        }),
    ]
}

impl Element {
    /// Its size in bytes; a struct's is looked up in `structs`.
    pub fn size(self, structs: &[Layout]) -> usize {
        match self {
            U8 => 1,
            U32 => 4,
            U64 | F64 => 8,
            Struct(name) => structs
                .iter()
                .find(|l| l.rust_name == name)
                .map_or(0, |l| l.size),
        }
    }

    fn ctype(self) -> String {
        match self {
            U8 => "ctypes.c_uint8".into(),
            U32 => "ctypes.c_uint32".into(),
            U64 => "ctypes.c_uint64".into(),
            F64 => "ctypes.c_double".into(),
            Struct(name) => name.into(),
        }
    }
}

/// The constants of each payload the protocol needs (flags, statuses, kinds), by Rust name.
pub fn constants() -> Vec<(&'static str, Vec<(&'static str, u64)>)> {
    vec![
        (
            "StateSample",
            vec![
                ("FLAG_FINAL", StateSample::FLAG_FINAL.into()),
                ("FLAG_SKIPPED", StateSample::FLAG_SKIPPED.into()),
            ],
        ),
        (
            "AppliedSample",
            vec![
                ("NO_SOURCE", AppliedSample::NO_SOURCE),
                ("STATUS_APPLIED", AppliedSample::STATUS_APPLIED.into()),
                (
                    "STATUS_FAILSAFE_DEADLINE_MISS",
                    AppliedSample::STATUS_FAILSAFE_DEADLINE_MISS.into(),
                ),
                (
                    "STATUS_FAILSAFE_REJECTED",
                    AppliedSample::STATUS_FAILSAFE_REJECTED.into(),
                ),
                ("STATUS_SKIPPED", AppliedSample::STATUS_SKIPPED.into()),
            ],
        ),
        (
            "ControlSample",
            vec![
                ("START", ControlSample::START.into()),
                ("STOP", ControlSample::STOP.into()),
                ("ACTIVATE_EPOCH", ControlSample::ACTIVATE_EPOCH.into()),
            ],
        ),
        (
            "ReadySample",
            vec![
                ("PLANT", ReadySample::PLANT.into()),
                ("CONTROLLER", ReadySample::CONTROLLER.into()),
                ("REFERENCE", ReadySample::REFERENCE.into()),
                ("BRIDGE", ReadySample::BRIDGE.into()),
            ],
        ),
    ]
}

/// The `ctypes` module of every payload (`python/asv_node/samples.py`): one `Structure` per
/// type, fields in order with their element types and counts, each with `TYPE_NAME` (and the
/// `type_name()` iceoryx2's Python binding asks a payload for), `SIZE`, `ALIGN`, `OFFSETS` as
/// measured in Rust and the type's protocol constants; then every service with its QoS
/// ([`crate::spec::ALL`]), so that a Python process opens them exactly as the Rust ones do.
pub fn python_module() -> String {
    let all = layouts();
    let mut out = String::from(
        "# Generated from the Rust payload types by `asv_ipc::layout::python_module`; do not edit.\n\
         # `cargo test -p asv-ipc` fails when this file and the Rust types disagree; regenerate\n\
         # it with `ASV_WRITE_PYTHON_SAMPLES=1 cargo test -p asv-ipc python_samples`.\n\
         \"\"\"The ASV loop's iceoryx2 payloads as ctypes structures, byte for byte the Rust ones.\"\"\"\n\n\
         import ctypes\n",
    );
    out.push_str(&format!("\nPAYLOAD_VERSION = {}\n", crate::PAYLOAD_VERSION));
    out.push_str(&format!(
        "# The service attribute that carries it.\nVERSION_KEY = \"{}\"\n",
        crate::VERSION_KEY
    ));
    let constants = constants();
    for l in &all {
        python_class(&mut out, l, &constants);
    }
    out.push_str("\n\nPAYLOADS = [");
    out.push_str(
        &all.iter()
            .map(|l| l.rust_name)
            .collect::<Vec<_>>()
            .join(", "),
    );
    out.push_str("]\n");
    python_services(&mut out);
    out.push_str(&format!(
        "\n# References a late subscriber asks for (the generator runs ahead of the plant).\nREFERENCE_HISTORY = {}\n",
        crate::spec::REFERENCE_HISTORY
    ));
    out
}

/// One payload's ctypes class: its name, size, alignment, field offsets, the constants it
/// carries and its fields, so that Python reads the same bytes.
fn python_class(
    out: &mut String,
    l: &Layout,
    constants: &[(&'static str, Vec<(&'static str, u64)>)],
) {
    out.push_str(&format!("\n\nclass {}(ctypes.Structure):\n", l.rust_name));
    out.push_str(&format!("    TYPE_NAME = \"{}\"\n", l.type_name));
    out.push_str(&format!("    SIZE = {}\n", l.size));
    out.push_str(&format!("    ALIGN = {}\n", l.align));
    let offsets: Vec<String> = l
        .fields
        .iter()
        .map(|f| format!("\"{}\": {}", f.name, f.offset))
        .collect();
    out.push_str(&format!("    OFFSETS = {{{}}}\n", offsets.join(", ")));
    for (_, list) in constants.iter().filter(|(n, _)| *n == l.rust_name) {
        for (name, value) in list {
            out.push_str(&format!("    {name} = {value}\n"));
        }
    }
    out.push_str("    _fields_ = [\n");
    for f in &l.fields {
        let t = match f.count {
            1 => f.element.ctype(),
            n => format!("{} * {n}", f.element.ctype()),
        };
        out.push_str(&format!("        (\"{}\", {t}),\n", f.name));
    }
    out.push_str(
        "    ]\n\n    @classmethod\n    def type_name(cls):\n        return cls.TYPE_NAME\n",
    );
}

/// The `ServiceSpec` class and one instance per service of [`crate::spec::ALL`], with the
/// QoS every process opens it with.
fn python_services(out: &mut String) {
    out.push_str(
        "\n\nclass ServiceSpec:\n    \"\"\"One publish-subscribe service and its paired event service, with the QoS every\n    process opens it with (`asv_ipc::spec`).\"\"\"\n\n    \
         __slots__ = (\"name\", \"event_name\", \"subscriber_max_buffer_size\", \"default_buffer_size\",\n                 \
         \"history_size\", \"max_publishers\", \"max_subscribers\", \"max_nodes\")\n\n    \
         def __init__(self, **kw):\n        for k in self.__slots__:\n            setattr(self, k, kw[k])\n\n    \
         def __repr__(self):\n        return f\"ServiceSpec({self.name!r})\"\n\n",
    );
    for s in crate::spec::ALL {
        let var = s
            .name
            .trim_start_matches("asv/")
            .replace('-', "_")
            .to_uppercase();
        out.push_str(&format!(
            "\n{var} = ServiceSpec(\n    name=\"{}\",\n    event_name=\"{}\",\n    subscriber_max_buffer_size={},\n    \
             default_buffer_size={},\n    history_size={},\n    max_publishers={},\n    max_subscribers={},\n    max_nodes={},\n)\n",
            s.name,
            s.event_name,
            s.subscriber_max_buffer_size,
            s.default_buffer_size,
            s.history_size,
            s.max_publishers,
            s.max_subscribers,
            s.max_nodes
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_tile_each_struct_without_gaps_or_overlaps() {
        let all = layouts();
        assert_eq!(all.len(), 11);
        for l in &all {
            let mut end = 0;
            for f in &l.fields {
                assert_eq!(
                    f.offset, end,
                    "{}.{}: a gap or an overlap",
                    l.rust_name, f.name
                );
                assert_eq!(
                    f.size,
                    f.element.size(&all) * f.count,
                    "{}.{}: the element type and count say another size",
                    l.rust_name,
                    f.name
                );
                end = f.offset + f.size;
            }
            assert_eq!(end, l.size, "{}: trailing padding", l.rust_name);
        }
    }

    #[test]
    fn python_samples_are_the_generated_module() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../python/asv_node/samples.py");
        let generated = python_module();
        if std::env::var_os("ASV_WRITE_PYTHON_SAMPLES").is_some() {
            std::fs::write(path, &generated).expect("writing the module");
        }
        let committed = std::fs::read_to_string(path).unwrap_or_default();
        assert!(
            committed == generated,
            "{path} differs from the Rust payloads; regenerate it with \
             ASV_WRITE_PYTHON_SAMPLES=1 cargo test -p asv-ipc python_samples"
        );
    }
}
