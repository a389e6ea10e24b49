//! `run.json`: what produced a run folder — the asv build, the command line, the machine, the
//! scheduling and the controller timeline — and the time stamp that names the folder. The one
//! definition that writes and reads the file.

use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use super::timing_json::{FailoverRecord, RestartRecord, SwapRecord};
use crate::record::ControllerLabel;

/// The file's name in a run folder.
pub const RUN_JSON: &str = "run.json";
/// The copy of the scenario file as it was read, in a run folder.
pub const SCENARIO_COPY: &str = "scenario.toml";
/// Version of `run.json`'s layout; fields are only ever added.
pub const RUN_JSON_FORMAT: u32 = 1;
/// The largest `run.json` read back (a long run with many restarts stays far below).
pub const MAX_RUN_JSON_BYTES: u64 = 16 << 20;

/// A moment in UTC, to the second: names folders (`2026-12-14T16-05-03`, which sorts and is a
/// valid file name everywhere) and stamps `run.json` (`2026-12-14T16:05:03Z`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stamp {
    /// Seconds since 1970-01-01T00:00:00Z.
    pub unix_s: i64,
}

impl Stamp {
    /// Now (1970 if the clock is before it).
    pub fn now() -> Self {
        let unix_s = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| i64::try_from(d.as_secs()).unwrap_or(i64::MAX));
        Self { unix_s }
    }

    fn civil(self) -> (i64, u32, u32, u32, u32, u32) {
        let days = self.unix_s.div_euclid(86_400);
        let secs = self.unix_s.rem_euclid(86_400) as u32;
        let (y, m, d) = civil_from_days(days);
        (y, m, d, secs / 3600, secs / 60 % 60, secs % 60)
    }

    /// `YYYY-MM-DDTHH-MM-SS` (UTC): the first part of a default folder name.
    pub fn folder(self) -> String {
        let (y, mo, d, h, mi, s) = self.civil();
        format!("{y:04}-{mo:02}-{d:02}T{h:02}-{mi:02}-{s:02}")
    }

    /// RFC 3339 in UTC, `YYYY-MM-DDTHH:MM:SSZ`.
    pub fn rfc3339(self) -> String {
        let (y, mo, d, h, mi, s) = self.civil();
        format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}Z")
    }

    /// Back from [`Stamp::rfc3339`]'s `YYYY-MM-DDTHH:MM:SSZ` (what `started_utc` holds), so
    /// that `asv export` dates `run.mcap` as the run did; `None` for any other text.
    pub fn parse_rfc3339(text: &str) -> Option<Self> {
        let b = text.as_bytes();
        let shape = b.len() == 20
            && [
                (4, b'-'),
                (7, b'-'),
                (10, b'T'),
                (13, b':'),
                (16, b':'),
                (19, b'Z'),
            ]
            .iter()
            .all(|&(i, c)| b[i] == c);
        let num = |r: std::ops::Range<usize>| -> Option<u32> {
            let part = text.get(r)?;
            part.bytes()
                .all(|c| c.is_ascii_digit())
                .then(|| part.parse().ok())?
        };
        let (y, mo, d) = (num(0..4)?, num(5..7)?, num(8..10)?);
        let (h, mi, s) = (num(11..13)?, num(14..16)?, num(17..19)?);
        let days = days_from_civil(i64::from(y), mo, d);
        let stamp = Self {
            unix_s: days * 86_400 + i64::from(h * 3600 + mi * 60 + s),
        };
        // Out-of-range fields (month 13, 25:00) do not survive the round trip.
        (shape && stamp.rfc3339() == text).then_some(stamp)
    }

    /// Nanoseconds since 1970 (0 before it): tick 0's time in `run.mcap`.
    pub fn unix_ns(self) -> u64 {
        u64::try_from(self.unix_s).map_or(0, |s| s.saturating_mul(1_000_000_000))
    }
}

/// The day count from 1970-01-01 of a civil date: the inverse of [`civil_from_days`].
fn days_from_civil(y: i64, m: u32, d: u32) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y.rem_euclid(400);
    let mp = i64::from((m + 9) % 12);
    let doy = (153 * mp + 2) / 5 + i64::from(d) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Year, month (1–12) and day (1–31) of a day count from 1970-01-01, in the proleptic
/// Gregorian calendar (H. Hinnant's `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

/// The default name of a folder: the stamp, then the parts (scenario, controller, mode, …)
/// joined by `_`, each reduced to letters, digits, `-` and `.` so that none can name another
/// folder or hide a separator.
pub fn folder_name(stamp: Stamp, parts: &[&str]) -> String {
    let mut name = stamp.folder();
    for part in parts {
        let clean: String = part
            .chars()
            .take(64)
            .map(|c| match c {
                c if c.is_ascii_alphanumeric() || c == '-' || c == '.' => c,
                _ => '-',
            })
            .collect();
        let clean = clean.trim_start_matches('.');
        if !clean.is_empty() {
            name.push('_');
            name.push_str(clean);
        }
    }
    name
}

/// `run.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// [`RUN_JSON_FORMAT`].
    pub format: u32,
    /// The subcommand: `simulate`, `run`, `compare`, `report`, `bench` or `replay`.
    pub command: String,
    /// The command line as given, program first.
    pub command_line: Vec<String>,
    /// `asv`'s version.
    pub asv_version: String,
    /// The commit `asv` was built from, when it was built from a git checkout.
    pub git_commit: Option<String>,
    /// When the command started (RFC 3339, UTC).
    pub started_utc: String,
    /// The folder's name.
    pub folder: String,
    /// `asv run`'s session id (its iceoryx2 prefix, what `asv status` and `asv swap --run`
    /// name); none for in-process commands.
    pub run_id: Option<String>,
    /// What was run, where the command runs one scenario.
    pub scenario: Option<ScenarioRef>,
    /// The controller that started the run (a kind or an external law's name).
    pub controller: Option<String>,
    /// `simulate`, `realtime` or `lockstep`.
    pub mode: Option<String>,
    /// The machine.
    pub host: Machine,
    /// Scheduling of the loop processes (of `asv` itself for in-process commands).
    pub scheduling: Scheduling,
    /// Who produced the commands, tick range by tick range.
    pub controller_timeline: Vec<TimelineEntry>,
}

/// The scenario a folder's run used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioRef {
    /// Its `name`.
    pub name: String,
    /// The file as given on the command line.
    pub source: String,
    /// Its copy in the folder (`scenario.toml`), byte for byte.
    pub copy: String,
    /// Tick period, s.
    pub dt: f64,
    /// The run length asked for (after `--duration`), s.
    pub duration_s: f64,
    /// Swaps scheduled by the file and `--swap-at`.
    pub scheduled_swaps: Vec<PlannedSwap>,
}

/// A swap the scenario and `--swap-at` scheduled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannedSwap {
    /// First tick of the new controller.
    pub tick: u64,
    /// Its kind.
    pub controller: String,
}

/// One controller instance's stretch of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimelineEntry {
    /// First tick whose command it produced.
    pub first_tick: u64,
    /// Last such tick.
    pub last_tick: u64,
    /// The instance, e.g. `fuzzy-pid#2`.
    pub controller: String,
    /// `start`, `swap`, `restart` or `failover` (a remote controller went quiet and the
    /// local fallback took over).
    pub cause: String,
    /// For a restart: what happened to the instance before; for a failover: which remote
    /// controller was lost, and why.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

impl RunInfo {
    /// Reads `DIR/run.json` (at most [`MAX_RUN_JSON_BYTES`]); the error reads
    /// `DIR/run.json: reason`.
    pub fn read(dir: &Path) -> Result<Self, String> {
        crate::json::read(&dir.join(RUN_JSON), MAX_RUN_JSON_BYTES)
    }
}

/// A process's scheduling policy and priority (`run.json`), as `sched_getscheduler` gives it.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Scheduling {
    /// `SCHED_OTHER`, `SCHED_FIFO`, `SCHED_RR`, `SCHED_BATCH`, `SCHED_IDLE` or
    /// `SCHED_DEADLINE`.
    pub policy: String,
    /// The static priority: 1–99 for `SCHED_FIFO`/`SCHED_RR`, 0 otherwise.
    pub priority: i32,
}

impl Default for Scheduling {
    fn default() -> Self {
        Self {
            policy: "SCHED_OTHER".into(),
            priority: 0,
        }
    }
}

/// The machine a run ran on (`run.json`).
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct Machine {
    /// Host name (`uname -n`).
    pub name: String,
    /// Kernel release (`uname -r`).
    pub kernel: String,
    /// CPU model (`model name` of `/proc/cpuinfo`; empty where it has none).
    pub cpu_model: String,
    /// CPUs this process may run on.
    pub cpus: usize,
}

/// What a run's `timing.json` says about its controller changes: swaps, restarts and
/// failovers to the local fallback.
pub type Events<'a> = (&'a [SwapRecord], &'a [RestartRecord], &'a [FailoverRecord]);

/// The timeline of a run from its stretches (`asv::metrics::Accumulator::stretches`):
/// each change named a swap when `swaps` lists it (or when there is no such list: in-process
/// runs have no restarts), else a restart, with the reason of the last controller restart at
/// or before it.
pub fn timeline(
    stretches: &[(u64, u64, ControllerLabel)],
    events: Option<Events<'_>>,
) -> Vec<TimelineEntry> {
    stretches
        .iter()
        .enumerate()
        .map(|(i, &(first, last, label))| {
            let controller = label.to_string();
            let (cause, reason) = match (i, events) {
                (0, _) => ("start", None),
                (_, None) => ("swap", None),
                (_, Some((swaps, restarts, failovers))) => {
                    if let Some(f) = failovers.iter().find(|f| {
                        f.to == controller
                            && swaps.iter().any(|s| s.tick == first && s.to == controller)
                    }) {
                        ("failover", Some(format!("{}: {}", f.from, f.cause)))
                    } else if swaps.iter().any(|s| s.tick == first && s.to == controller) {
                        ("swap", None)
                    } else {
                        let reason = restarts
                            .iter()
                            .rfind(|r| r.process == "controller" && r.tick <= first)
                            .map(|r| r.reason.clone());
                        ("restart", reason)
                    }
                }
            };
            TimelineEntry {
                first_tick: first,
                last_tick: last,
                controller,
                cause: cause.into(),
                reason,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use asv_controller::ControllerKind;

    #[test]
    fn stamps_are_utc_calendar_times() {
        assert_eq!(Stamp { unix_s: 0 }.rfc3339(), "1970-01-01T00:00:00Z");
        // 2026-12-14T16:05:03Z, the example; and a leap day.
        let s = Stamp {
            unix_s: 1_797_264_303,
        };
        assert_eq!(s.folder(), "2026-12-14T16-05-03");
        assert_eq!(s.rfc3339(), "2026-12-14T16:05:03Z");
        assert_eq!(
            Stamp {
                unix_s: 951_782_400
            }
            .rfc3339(),
            "2000-02-29T00:00:00Z"
        );
        assert_eq!(
            Stamp { unix_s: -1 }.rfc3339(),
            "1969-12-31T23:59:59Z",
            "before 1970"
        );
    }

    /// `asv export` dates `run.mcap` from `started_utc`: the text reads back as the stamp that
    /// wrote it, and anything else is refused rather than misread.
    #[test]
    fn started_utc_parses_back_to_its_stamp() {
        for unix_s in [0, 951_782_400, 1_797_264_303, 4_102_444_799] {
            let s = Stamp { unix_s };
            assert_eq!(Stamp::parse_rfc3339(&s.rfc3339()), Some(s));
        }
        assert_eq!(
            Stamp::parse_rfc3339("2026-12-14T16:05:03Z").map(Stamp::unix_ns),
            Some(1_797_264_303_000_000_000)
        );
        for bad in [
            "",
            "2026-12-14 16:05:03Z",
            "2026-13-14T16:05:03Z",
            "2026-02-30T16:05:03Z",
            "2026-12-14T16:05:03+01:00",
            "+026-12-14T16:05:03Z",
        ] {
            assert_eq!(Stamp::parse_rfc3339(bad), None, "{bad}");
        }
    }

    #[test]
    fn folder_names_keep_only_safe_characters() {
        let s = Stamp {
            unix_s: 1_797_264_303,
        };
        assert_eq!(
            folder_name(s, &["circular", "pid", "realtime"]),
            "2026-12-14T16-05-03_circular_pid_realtime"
        );
        assert_eq!(
            folder_name(s, &["../x", "my law/v2", "", "..hidden"]),
            "2026-12-14T16-05-03_-x_my-law-v2_hidden"
        );
    }

    #[test]
    fn the_timeline_names_swaps_and_restarts() {
        let pid = |e| ControllerLabel::builtin(ControllerKind::Pid, e);
        let fuzzy = |e| ControllerLabel::builtin(ControllerKind::FuzzyPid, e);
        let b = [(0, 9, pid(1)), (10, 19, pid(2)), (20, 24, fuzzy(3))];
        let swaps = [SwapRecord {
            tick: 20,
            from: "pid#2".into(),
            to: "fuzzy-pid#3".into(),
            command_jump: 0.0,
            largest_change_before: 0.0,
        }];
        let restarts = [RestartRecord {
            tick: 9,
            process: "controller".into(),
            reason: "exited with signal 9".into(),
        }];
        let e = timeline(&b, Some((&swaps, &restarts, &[])));
        let summary: Vec<_> = e
            .iter()
            .map(|e| {
                (
                    e.first_tick,
                    e.last_tick,
                    e.controller.as_str(),
                    e.cause.as_str(),
                    e.reason.as_deref(),
                )
            })
            .collect();
        assert_eq!(
            summary,
            [
                (0, 9, "pid#1", "start", None),
                (10, 19, "pid#2", "restart", Some("exited with signal 9")),
                (20, 24, "fuzzy-pid#3", "swap", None),
            ]
        );
        assert_eq!(
            timeline(&b, None)[1].cause,
            "swap",
            "in process, every change is a swap"
        );
        assert!(timeline(&[], None).is_empty());
    }
}
