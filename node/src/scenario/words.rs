//! Turning serde's and the file system's complaints into the words a scenario's author reads:
//! `file: key: reason` with the key as written in the file.

use std::path::Path;

use super::file::{DisturbanceFile, ScenarioFile, TrajectoryFile, TAGGED_TABLES};

/// Largest scenario file, bytes (1 MiB; the shipped ones are about 4 kB). Nothing larger is
/// read, so a huge or endless file cannot exhaust memory.
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// A number as a user would write it: `1e9`, not `1000000000`; `1e-6`, not `0.000001`; but
/// `100` and `10000001` as they are.
pub(super) fn number(x: f64) -> String {
    let plain = format!("{x}");
    let exponent = format!("{x:e}");
    if x == 0.0 || (1e-3..1e7).contains(&x.abs()) || plain.len() <= exponent.len() {
        plain
    } else {
        exponent
    }
}

/// Text from the user, quoted and cut short (a message is one line, not the input back).
pub(super) fn quoted(s: &str) -> String {
    const MAX: usize = 40;
    if s.chars().count() > MAX {
        let head: String = s.chars().take(MAX).collect();
        format!("{:?}…", head)
    } else {
        format!("{s:?}")
    }
}

/// The text of a scenario file: only a regular file (a FIFO, device, socket or folder could
/// block or never end) of at most [`MAX_FILE_BYTES`], in UTF-8, read by [`asv_files::read`].
pub(super) fn read_limited(path: &Path) -> Result<String, String> {
    use asv_files::read::{open_regular, read_bounded, Links};
    use std::io::ErrorKind;
    let too_big = |len: String| {
        format!("is {len} bytes; a scenario file may have at most {MAX_FILE_BYTES} bytes (1 MiB)")
    };
    let file = open_regular(path, Links::Follow).map_err(|e| match e.kind() {
        ErrorKind::InvalidInput => e.to_string(),
        _ => format!("cannot open: {}", io_words(&e)),
    })?;
    let len = file.metadata().map_or(0, |m| m.len());
    if len > MAX_FILE_BYTES {
        return Err(too_big(len.to_string()));
    }
    // The size may have grown since: the read stops one byte past the limit.
    read_bounded(file, MAX_FILE_BYTES).map_err(|e| match e.kind() {
        ErrorKind::FileTooLarge => too_big(format!("more than {MAX_FILE_BYTES}")),
        ErrorKind::InvalidData => format!("is {e}"),
        _ => format!("cannot read: {}", io_words(&e)),
    })
}

/// An I/O error without the `(os error N)` tail.
pub(super) fn io_words(e: &std::io::Error) -> String {
    let text = e.to_string();
    match text.rsplit_once(" (os error") {
        Some((words, _)) => words.to_string(),
        None => text,
    }
}

/// Rewrites a table tagged by `kind` (`kind = "circle"`, `radius = 5.0`) as
/// `circle = { radius = 5.0 }`, the form serde reads with every key's path intact.
pub(super) fn untag(table: &mut toml::Table, key: &str) -> Result<(), (String, String)> {
    let Some(toml::Value::Table(t)) = table.get_mut(key) else {
        // Absent, or not a table: serde says what is wrong.
        return Ok(());
    };
    match t.remove("kind") {
        None => Err((format!("{key}.kind"), "missing".into())),
        Some(toml::Value::String(kind)) => {
            let params = std::mem::take(t);
            t.insert(kind, toml::Value::Table(params));
            Ok(())
        }
        Some(other) => {
            let names = if key == "reference" {
                names_of::<TrajectoryFile>()
            } else {
                names_of::<DisturbanceFile>()
            };
            Err((
                format!("{key}.kind"),
                format!("expected {names}, got {}", value_words(&other)),
            ))
        }
    }
}

/// A TOML value as a message names it.
pub(super) fn value_words(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => format!("the string {}", quoted(s)),
        toml::Value::Integer(i) => i.to_string(),
        toml::Value::Float(x) => number(*x),
        toml::Value::Boolean(b) => b.to_string(),
        toml::Value::Datetime(d) => format!("the date {d}"),
        toml::Value::Array(_) => "an array".into(),
        toml::Value::Table(_) => "a table".into(),
    }
}

/// A serde error at `path` of `tree` in the scenario's words: the full key and the reason.
/// Serde's messages name Rust types (`f64`, `struct SimulationFile`, `unit variant`); users
/// wrote TOML.
pub(super) fn plain_error(
    tree: &toml::Value,
    path: &serde_path_to_error::Path,
    message: &str,
) -> (String, String) {
    use serde_path_to_error::Segment;
    let mut key = String::new();
    for segment in path {
        match segment {
            Segment::Seq { index } => key.push_str(&format!("[{index}]")),
            Segment::Map { key: k } => {
                if !key.is_empty() {
                    key.push('.');
                }
                key.push_str(k);
            }
            // The variant of a tagged table is its `kind`, not a key of its own.
            Segment::Enum { .. } | Segment::Unknown => {}
        }
    }
    let (key, reason) = plain_reason(tree, path, key, message);
    if key.is_empty() {
        ("(top level)".into(), reason)
    } else {
        (key, reason)
    }
}

/// The key (extended where serde names the parent) and the reason for one serde message.
pub(super) fn plain_reason(
    tree: &toml::Value,
    path: &serde_path_to_error::Path,
    key: String,
    message: &str,
) -> (String, String) {
    let child = |field: &str| {
        if key.is_empty() {
            field.to_string()
        } else {
            format!("{key}.{field}")
        }
    };
    // serde reports a missing field at its parent table: name the field itself.
    if let Some(field) = message
        .strip_prefix("missing field `")
        .and_then(|r| r.strip_suffix('`'))
    {
        return (child(field), "missing".into());
    }
    if let Some(rest) = message.strip_prefix("unknown field `") {
        let names = choices(rest.split_once("`, ").map_or("", |(_, allowed)| allowed));
        let reason = if names.is_empty() {
            "unknown key; this table takes no other keys".to_string()
        } else {
            format!("unknown key; expected one of {names}")
        };
        return (key, reason);
    }
    if let Some(rest) = message.strip_prefix("unknown variant `") {
        let (got, allowed) = rest.split_once("`, ").unwrap_or((rest, ""));
        // The variant of a tagged table is its `kind`.
        let key = if TAGGED_TABLES.contains(&key.as_str()) {
            child("kind")
        } else {
            key
        };
        return (
            key,
            format!("expected one of {}, got {}", choices(allowed), quoted(got)),
        );
    }
    if let Some(reason) = wrong_value(tree, path, &key, message) {
        return (key, reason);
    }
    if let Some(reason) = wrong_length(tree, path, message) {
        return (key, reason);
    }
    (
        key,
        message.replace("field", "key").replace("variant", "name"),
    )
}

/// serde's "invalid type" or "invalid value" in plain words, with the value as the file has
/// it; `None` for other messages.
fn wrong_value(
    tree: &toml::Value,
    path: &serde_path_to_error::Path,
    key: &str,
    message: &str,
) -> Option<String> {
    for prefix in ["invalid type: ", "invalid value: "] {
        if let Some((got, expected)) = message
            .strip_prefix(prefix)
            .and_then(|r| r.rsplit_once(", expected "))
        {
            // A name (of a controller, a rule term) given as another kind of value: serde
            // says only "string only"; a name it cannot know makes it list the names.
            let expected = match probe(tree, path, toml::Value::String("\u{0}".into())) {
                _ if TAGGED_TABLES.contains(&key) => "a table".into(),
                Some(m) if expected.contains("string only") => m
                    .split_once(", expected ")
                    .map(|(_, allowed)| format!("one of {}", choices(allowed)))
                    .unwrap_or_else(|| "a name".into()),
                _ => expected_words(expected),
            };
            let got = value_at(tree, path).map_or_else(|| got_words(got), |v| value_words(&v));
            return Some(format!("expected {expected}, got {got}"));
        }
    }
    None
}

/// serde's "invalid length" of an array in plain words; `None` for other messages.
fn wrong_length(
    tree: &toml::Value,
    path: &serde_path_to_error::Path,
    message: &str,
) -> Option<String> {
    let (n, expected) = message
        .strip_prefix("invalid length ")
        .and_then(|r| r.split_once(", expected "))?;
    // Too long an array: serde says only "fewer elements"; an empty one makes it say
    // how many.
    let expected = if expected.starts_with("fewer") {
        probe(tree, path, toml::Value::Array(Vec::new()))
            .and_then(|m| m.split_once(", expected ").map(|(_, e)| e.to_string()))
            .map_or_else(|| "fewer values".into(), |e| expected_words(&e))
    } else {
        expected_words(expected)
    };
    Some(format!("expected {expected}, got an array of {n}"))
}

/// The value at `path` of `tree` (a copy: serde's path runs through the rewritten tables).
pub(super) fn value_at(
    tree: &toml::Value,
    path: &serde_path_to_error::Path,
) -> Option<toml::Value> {
    let mut tree = tree.clone();
    value_at_mut(&mut tree, path).map(|v| v.clone())
}

pub(super) fn value_at_mut<'a>(
    tree: &'a mut toml::Value,
    path: &serde_path_to_error::Path,
) -> Option<&'a mut toml::Value> {
    use serde_path_to_error::Segment;
    let mut at = tree;
    for segment in path {
        at = match (segment, at) {
            (Segment::Map { key } | Segment::Enum { variant: key }, toml::Value::Table(t)) => {
                t.get_mut(key)?
            }
            (Segment::Seq { index }, toml::Value::Array(a)) => a.get_mut(*index)?,
            _ => return None,
        };
    }
    Some(at)
}

/// Asks serde again with the value at `path` replaced by `probe`, to learn what it expects
/// there when its first message does not say: its message if it fails at the same place.
pub(super) fn probe(
    tree: &toml::Value,
    path: &serde_path_to_error::Path,
    probe: toml::Value,
) -> Option<String> {
    let mut tree = tree.clone();
    *value_at_mut(&mut tree, path)? = probe;
    let e = serde_path_to_error::deserialize::<_, ScenarioFile>(tree).err()?;
    (e.path().to_string() == path.to_string()).then(|| e.inner().message().to_string())
}

/// `"a", "b"` from serde's list of names (`` `a` or `b` ``, `` one of `a`, `b` ``).
pub(super) fn choices(serde_list: &str) -> String {
    serde_list
        .split('`')
        .skip(1)
        .step_by(2)
        .map(|name| format!("{name:?}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `one of "a", "b"`: the names an enum of the scenario takes, asked of serde itself (by
/// offering it a name no enum has), so the list cannot drift from the types.
pub(super) fn names_of<T: serde::de::DeserializeOwned>() -> String {
    use serde::de::IntoDeserializer;
    let probe: serde::de::value::StrDeserializer<'_, serde::de::value::Error> =
        "\u{0}".into_deserializer();
    match T::deserialize(probe) {
        Err(e) => match e.to_string().split_once(", expected ") {
            Some((_, allowed)) => format!("one of {}", choices(allowed)),
            None => "a name".into(),
        },
        Ok(_) => "a name".into(),
    }
}

/// What serde expected, in the scenario's words.
pub(super) fn expected_words(expected: &str) -> String {
    let e = expected.trim();
    let unsigned_max = match e {
        "u8" => Some(u64::from(u8::MAX)),
        "u16" => Some(u64::from(u16::MAX)),
        "u32" => Some(u64::from(u32::MAX)),
        "u64" | "usize" => Some(u64::MAX),
        _ => None,
    };
    if let Some(max) = unsigned_max {
        return format!("a whole number from 0 to {max}");
    }
    if let Some(n) = e.strip_prefix("an array of length ") {
        return format!("an array of {n} values");
    }
    if e.starts_with("struct ") || e.contains("map") {
        return "a table".into();
    }
    match e {
        "f64" | "f32" => "a number",
        "i8" | "i16" | "i32" | "i64" | "isize" => "a whole number",
        "a string" | "a borrowed string" | "a character" => "a string",
        "a boolean" => "true or false",
        "a sequence" => "an array",
        _ => "a value of another kind",
    }
    .into()
}

/// What serde got instead (`string "ten"`, `` integer `5` ``), in the scenario's words.
pub(super) fn got_words(got: &str) -> String {
    let got = got.trim();
    if let Some(s) = got.strip_prefix("string ") {
        // serde prints it debug-quoted; quote the unescaped text again, cut short.
        let inner = s.strip_prefix('"').and_then(|s| s.strip_suffix('"'));
        return format!("the string {}", quoted(inner.unwrap_or(s)));
    }
    for prefix in ["integer `", "floating point `", "boolean `"] {
        if let Some(v) = got.strip_prefix(prefix).and_then(|r| r.strip_suffix('`')) {
            return v.to_string();
        }
    }
    match got {
        "sequence" => "an array",
        "map" => "a table",
        "unit" => "nothing",
        _ => "a value of another kind",
    }
    .into()
}

/// 1-based line and column of byte offset `pos`.
pub(super) fn line_col(text: &str, pos: usize) -> (usize, usize) {
    // A span inside a character (it should not be) counts from the character's start.
    let mut end = pos.min(text.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let before = &text[..end];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// The first NaN or infinite float in a TOML tree, with its dotted path.
pub(super) fn first_non_finite(v: &toml::Value, path: &str) -> Option<(String, f64)> {
    match v {
        toml::Value::Float(x) if !x.is_finite() => Some((path.to_string(), *x)),
        toml::Value::Table(t) => t.iter().find_map(|(k, v)| {
            let p = if path.is_empty() {
                k.clone()
            } else {
                format!("{path}.{k}")
            };
            first_non_finite(v, &p)
        }),
        toml::Value::Array(a) => a
            .iter()
            .enumerate()
            .find_map(|(i, v)| first_non_finite(v, &format!("{path}[{i}]"))),
        _ => None,
    }
}
