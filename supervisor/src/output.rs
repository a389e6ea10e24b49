//! Output folders and files (SPEC §7), shared by `asv simulate` and `asv run`.
//!
//! The rules, so that a folder never shows a run as something it is not:
//! - Folders we create are 0700 and files 0600. Every file is written as `NAME.partial`
//!   (created new, never through a symlink) and renamed to `NAME` once complete, so a planted
//!   symlink is never followed and a half-written file never carries its final name.
//! - `log.csv` is renamed last, after `timing.json` and `metrics.json`: a folder with
//!   `log.csv` is finished. A run that ended early (Ctrl-C, a failure) still gets its whole
//!   ticks as `log.csv`, with `"complete": false` in `metrics.json` and `timing.json`; a run
//!   that could not finish writing (disk full, killed) leaves only `log.csv.partial`.
//! - The folder is created when the first row is written: a run that ends before tick 0
//!   leaves no folder and no metrics.
//! - `--out` must be a missing path or an empty folder, or, with `--force`, a folder holding
//!   nothing but a run's files (which are deleted first); never a symlink or a file.

use std::ffi::OsStr;
use std::fs::{self, DirBuilder, File};
use std::io::{self, BufReader, BufWriter};
use std::os::unix::fs::DirBuilderExt;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::metrics::Accumulator;
use crate::writeback::Writeback;
use asv_run_folder::metrics_json::Metrics;
use asv_run_folder::record::histograms::{to_hdr, HDR_SUFFIX, HISTOGRAMS_DIR};
use asv_run_folder::record::mcap_log::{McapError, McapLog, McapOptions, RUN_MCAP};
use asv_run_folder::record::{
    read_rows, write_log, LogWriter, TickRecord, TickTiming, TimingHistograms, TimingWriter,
};
use asv_run_folder::run_json::{folder_name, timeline, RunInfo, Stamp, RUN_JSON, SCENARIO_COPY};
use asv_run_folder::timing_json::Timing;

use asv_files::{commit, create_partial, partial_path, write_err, write_file, WriteError};
/// Input the user must fix (a bad scenario or argument): `asv` exits with code 2.
pub use asv_node::BadInput;
use asv_run_folder::json::write as write_json;

/// The run was stopped by SIGINT or SIGTERM: `asv` exits with 130, as shells expect.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Interrupted(pub String);

/// The files a run writes into its folder: all `--force` deletes.
const RUN_FILES: [&str; 15] = [
    "compare.json",
    "study.csv",
    "study.svg",
    "study.png",
    "study.toml",
    asv_run_folder::summary_json::SUMMARY_JSON,
    "log.csv",
    "metrics.json",
    "timing.json",
    TIMING_CSV,
    RUN_JSON,
    SCENARIO_COPY,
    REPLAY_CSV,
    REPLAY_JSON,
    RUN_MCAP,
];
/// `asv replay`'s per-tick file.
pub const REPLAY_CSV: &str = "replay.csv";
/// Its summary.
pub use asv_run_folder::replay_json::REPLAY_JSON;
/// Where default folders go, relative to the working directory.
pub const RUNS_DIR: &str = "runs";
/// The link in [`RUNS_DIR`] to the newest folder created there.
pub const LATEST: &str = "latest";
/// `asv compare`'s run folders, named after the laws it runs.
const COMPARED: [&str; 2] = ["pid", "fuzzy-pid"];
/// The plots folder of `--plots`.
const PLOTS: &str = "plots";
/// `asv run`'s per-tick timing.
pub const TIMING_CSV: &str = "timing.csv";
/// Suffix of a file still being written.
use asv_files::atomic::PARTIAL;
/// Which `runs/latest…` link a command's default folder moves. `runs/latest` is the newest
/// *run* (`simulate`, `run`), the folder every command that reads a run takes (`report`,
/// `replay`, `export`, `tune --from`…); a tool's own folder, which holds no run of its own,
/// moves `runs/latest-<tool>` (`latest-compare`, `latest-replay`, …), so that no command
/// breaks the `runs/latest` the next one is given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Latest {
    /// `runs/latest`.
    Run,
    /// `runs/latest-<tool>`.
    Tool(&'static str),
}

impl Latest {
    /// The link's name in `runs/`.
    pub fn name(self) -> String {
        match self {
            Latest::Run => LATEST.to_string(),
            Latest::Tool(tool) => format!("{LATEST}-{tool}"),
        }
    }
}

/// Default folder names tried before giving up (`runs/NAME`, `runs/NAME-2`, …): a counter
/// only breaks ties of commands started in the same second.
const NAME_ATTEMPTS: u32 = 10_000;

/// Where a run's files will go, checked before the run starts; nothing exists on disk until
/// [`OutPlan::create`].
#[derive(Debug, Clone)]
pub struct OutPlan {
    target: Target,
    stamp: Stamp,
}

#[derive(Debug, Clone)]
enum Target {
    /// `--out DIR`; `force` empties the run files of an existing folder.
    Given { dir: PathBuf, force: bool },
    /// A new folder `runs/BASE` (or `runs/BASE-n`), then `latest`'s link pointing to it.
    Default { base: String, latest: Latest },
}

impl OutPlan {
    /// Checks `--out` (exit 2 if it cannot be used); without it, plans
    /// `runs/<UTC time>_<parts joined by _>` ([`folder_name`]) and the link `latest`.
    pub fn check(
        out: Option<PathBuf>,
        force: bool,
        latest: Latest,
        parts: &[&str],
    ) -> Result<Self> {
        let stamp = Stamp::now();
        let target = match out {
            Some(dir) => {
                check_out(&dir, force)?;
                Target::Given { dir, force }
            }
            None => Target::Default {
                base: folder_name(stamp, parts),
                latest,
            },
        };
        Ok(Self { target, stamp })
    }

    /// When the command started: the time in the folder's name and in `run.json`.
    pub fn stamp(&self) -> Stamp {
        self.stamp
    }

    /// Creates the folder (0700), or empties the run files of the existing one (`--force`).
    pub fn create(&self) -> Result<PathBuf> {
        match &self.target {
            Target::Given { dir, force } => {
                // Checked again: the folder may have changed since the run was planned.
                let existing = check_out(dir, *force)?;
                match existing {
                    Some(entries) => {
                        for e in entries {
                            remove_run_entry(&dir.join(e))?;
                        }
                    }
                    None => {
                        if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
                            DirBuilder::new()
                                .recursive(true)
                                .mode(0o700)
                                .create(parent)
                                .map_err(write_err(parent, "creating the folder"))?;
                        }
                        DirBuilder::new()
                            .mode(0o700)
                            .create(dir)
                            .map_err(write_err(dir, "creating the folder"))?;
                    }
                }
                Ok(dir.clone())
            }
            Target::Default { base, latest } => create_run_dir(base, *latest),
        }
    }
}

/// Checks an `--out` folder: `false` if it does not exist yet (the nearest existing ancestor
/// being a folder), `true` if it is a folder; a file, a symbolic link or a path under a file
/// is refused (exit 2). `asv report` and `asv compare`, which reuse a folder, check only this.
pub fn out_folder_exists(dir: &Path) -> Result<bool, BadInput> {
    let bad = |why: &str| BadInput(format!("--out: {}: {why}", dir.display()));
    let meta = match fs::symlink_metadata(dir) {
        Ok(m) => m,
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            // A missing folder: its nearest existing ancestor must be a folder.
            if let Some(a) = dir.ancestors().skip(1).find(|a| a.exists()) {
                if !a.as_os_str().is_empty() && !a.is_dir() {
                    return Err(bad(&format!("not a folder ({} is a file)", a.display())));
                }
            }
            return Ok(false);
        }
        Err(e) if e.raw_os_error() == Some(libc::ENOTDIR) => {
            return Err(bad("not a folder (a parent is a file)"))
        }
        Err(e) => return Err(bad(&format!("cannot inspect: {e}"))),
    };
    if meta.file_type().is_symlink() {
        return Err(bad(
            "is a symbolic link; refusing to follow it (name the folder itself)",
        ));
    }
    if !meta.is_dir() {
        return Err(bad("is a file"));
    }
    Ok(true)
}

/// Checks `--out`: `None` if it does not exist yet, else the entries `--force` will delete.
fn check_out(dir: &Path, force: bool) -> Result<Option<Vec<std::ffi::OsString>>> {
    if !out_folder_exists(dir)? {
        return Ok(None);
    }
    let bad = |why: &str| BadInput(format!("--out: {}: {why}", dir.display()));
    let mut entries = Vec::new();
    for e in fs::read_dir(dir).map_err(|e| bad(&format!("cannot list: {e}")))? {
        let e = e.map_err(|e| bad(&format!("cannot list: {e}")))?;
        entries.push(e.file_name());
    }
    if entries.is_empty() {
        return Ok(Some(entries));
    }
    if !force {
        return Err(bad("not empty (pass --force to replace the run's files in it)").into());
    }
    for name in &entries {
        if !is_run_entry(&dir.join(name), name) {
            return Err(bad(&format!(
                "holds `{}`, which is not a file of a run; refusing to empty it",
                name.to_string_lossy()
            ))
            .into());
        }
    }
    entries.sort();
    Ok(Some(entries))
}

/// Whether `--force` may delete `path`: a run file, a `.partial`, a plots folder holding
/// nothing but figures, or a histograms folder holding nothing but `.hdr` files.
fn is_run_entry(path: &Path, name: &OsStr) -> bool {
    let name = name.to_string_lossy();
    if RUN_FILES.contains(&name.as_ref()) || name.ends_with(PARTIAL) {
        return !path.is_dir() || path.is_symlink();
    }
    let ends_with =
        |suffixes: &'static [&'static str]| move |n: &str| suffixes.iter().any(|s| n.ends_with(s));
    let allowed: Box<dyn Fn(&str) -> bool> = match name.as_ref() {
        PLOTS => Box::new(ends_with(&[".svg", ".png", PARTIAL])),
        HISTOGRAMS_DIR => Box::new(ends_with(&[HDR_SUFFIX, PARTIAL])),
        asv_run_folder::logs::LOGS_DIR => {
            Box::new(ends_with(&[asv_run_folder::logs::LOG_SUFFIX, PARTIAL]))
        }
        // `asv compare`'s runs, one folder per law, each holding run files only.
        n if COMPARED.contains(&n) => {
            Box::new(|n: &str| RUN_FILES.contains(&n) || n.ends_with(PARTIAL))
        }
        _ => return false,
    };
    match fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => fs::read_dir(path).is_ok_and(|entries| {
            entries.into_iter().all(|e| {
                e.is_ok_and(|e| {
                    let n = e.file_name().to_string_lossy().into_owned();
                    e.file_type().is_ok_and(|t| !t.is_dir()) && allowed(&n)
                })
            })
        }),
        Ok(_) => true,
        Err(_) => false,
    }
}

/// Deletes one entry accepted by [`is_run_entry`]; symlinks are unlinked, never followed.
fn remove_run_entry(path: &Path) -> Result<()> {
    let meta = fs::symlink_metadata(path).map_err(write_err(path, "removing"))?;
    if meta.is_dir() {
        for e in fs::read_dir(path).map_err(write_err(path, "removing"))? {
            let p = e.map_err(write_err(path, "removing"))?.path();
            fs::remove_file(&p).map_err(write_err(&p, "removing"))?;
        }
        fs::remove_dir(path).map_err(write_err(path, "removing"))?;
    } else {
        fs::remove_file(path).map_err(write_err(path, "removing"))?;
    }
    Ok(())
}

/// Creates the first of `root/name(1)`, `root/name(2)`, … that does not exist, as 0700 and
/// atomically: `mkdir` either makes the folder or fails, so two runs never share one.
fn create_new_dir(root: &Path, name: impl Fn(u32) -> String) -> Result<PathBuf> {
    DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(root)
        .map_err(write_err(root, "creating the folder"))?;
    for n in 1..=NAME_ATTEMPTS {
        let dir = root.join(name(n));
        match DirBuilder::new().mode(0o700).create(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(write_err(&dir, "creating the folder")(e).into()),
        }
    }
    Err(anyhow::anyhow!(
        "{}: {NAME_ATTEMPTS} folders named {}… exist already",
        root.display(),
        name(1)
    ))
}

/// `run.mcap`'s options for a run of `scenario` started at `stamp` (its `started_utc`): the
/// reference path at every tick as the loop computes it, so that `asv export` of the log
/// gives the same bytes.
pub fn mcap_options(scenario: &asv_node::scenario::Scenario, stamp: Stamp) -> McapOptions {
    let reference = scenario.reference();
    let mut path = McapOptions::reference_points();
    for k in 0..scenario.ticks() {
        let [x, y, _] = reference.at(scenario.time_of(k)).eta;
        path.push(k, [x, y]);
    }
    McapOptions {
        start_utc_ns: stamp.unix_ns(),
        planned: scenario.ticks(),
        reference_path: path,
    }
}

/// Finishes `dir/NAME.partial` as an MCAP file, syncs it and renames it `NAME`.
pub fn finish_mcap_as(
    dir: &Path,
    name: &str,
    log: McapLog<BufWriter<File>>,
) -> Result<(), WriteError> {
    let path = partial_path(dir, name);
    log.finish()
        .map_err(McapError::into_io)
        .and_then(|w| w.into_inner().map_err(|e| e.into_error()))
        .and_then(|f| f.sync_all())
        .map_err(write_err(&path, "writing"))?;
    commit(dir, name)
}

/// Writes `dir/run.json` and, when there is a scenario, `dir/scenario.toml` (its text as
/// read): what every command's folder says about what produced it.
pub fn describe_dir(dir: &Path, info: &RunInfo, scenario_text: Option<&str>) -> Result<()> {
    if let Some(text) = scenario_text {
        write_file(dir, SCENARIO_COPY, text.as_bytes())?;
    }
    Ok(write_json(&dir.join(RUN_JSON), info)?)
}

/// Creates a new folder `runs/<UTC time>_<parts joined by _>` (with `-2`, `-3`, … only to
/// break a tie) and points `latest`'s link to it: the rule of every command's default folder.
pub fn prepare_named_dir(stamp: Stamp, latest: Latest, parts: &[&str]) -> Result<PathBuf> {
    create_run_dir(&folder_name(stamp, parts), latest)
}

fn create_run_dir(base: &str, latest: Latest) -> Result<PathBuf> {
    let root = Path::new(RUNS_DIR);
    let dir = create_new_dir(root, |n| match n {
        1 => base.to_string(),
        _ => format!("{base}-{n}"),
    })?;
    if let Some(name) = dir.file_name() {
        let link = latest.name();
        if let Err(e) = point_latest(root, &link, Path::new(name)) {
            tracing::warn!("{}: not updated: {e}", root.join(&link).display());
        }
    }
    Ok(dir)
}

/// Makes `root/LINK` a symbolic link to `target` (a name in `root`): a new link beside it,
/// renamed over the old one, so that the link is replaced whole and never followed. A
/// `LINK` that is not a link (a folder or file the user made) is left alone.
fn point_latest(root: &Path, link: &str, target: &Path) -> io::Result<()> {
    let latest = root.join(link);
    match fs::symlink_metadata(&latest) {
        Ok(m) if !m.file_type().is_symlink() => {
            return Err(io::Error::other("it is not a symbolic link; left as it is"))
        }
        _ => {}
    }
    let tmp = root.join(format!(".{link}.{}", std::process::id()));
    let _ = fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp)?;
    fs::rename(&tmp, &latest).inspect_err(|_| {
        let _ = fs::remove_file(&tmp);
    })
}

/// Writes `log.csv` into `dir` from rows in memory (atomically, 0600).
pub fn write_log_file(dir: &Path, records: &[TickRecord]) -> Result<()> {
    let mut buf = Vec::new();
    write_log(&mut buf, records).expect("writing to a Vec cannot fail");
    Ok(write_file(dir, "log.csv", &buf)?)
}

/// A failed write of the log, which stays as `log.csv.partial`.
fn log_write_error(dir: &Path, cause: io::Error) -> WriteError {
    WriteError {
        path: dir.join("log.csv"),
        what: "writing (the partial log is left as log.csv.partial)",
        cause,
    }
}

/// The output of one run as it streams: the folder, `log.csv.partial` growing row by row and
/// the metrics accumulated from the same rows; for rows that carry their timing (`asv run`),
/// `timing.csv.partial` beside it and the histograms of the same values.
#[derive(Debug)]
pub struct RunOutput {
    dir: PathBuf,
    log: LogWriter<BufWriter<Writeback>>,
    metrics: Accumulator,
    timing: Option<TimingOutput>,
    /// `run.json`, once [`RunOutput::describe`] gave it; its timeline comes from the metrics'
    /// stretches of the same rows.
    info: Option<RunInfo>,
    /// `run.mcap.partial` as it grows (`--mcap`).
    mcap: Option<McapLog<BufWriter<File>>>,
}

/// `timing.csv.partial` as it grows, and the histograms of its rows.
#[derive(Debug)]
struct TimingOutput {
    csv: TimingWriter<BufWriter<Writeback>>,
    hist: TimingHistograms,
}

impl TimingOutput {
    fn create(dir: &Path) -> Result<Self, WriteError> {
        let (path, file) = create_partial(dir, TIMING_CSV)?;
        let csv = TimingWriter::new(BufWriter::with_capacity(1 << 16, Writeback::new(file)))
            .map_err(write_err(&path, "writing"))?;
        Ok(Self {
            csv,
            hist: TimingHistograms::default(),
        })
    }

    fn push(&mut self, dir: &Path, t: &TickTiming) -> Result<(), WriteError> {
        self.csv
            .row(t)
            .map_err(write_err(&partial_path(dir, TIMING_CSV), "writing"))?;
        self.hist.record(t);
        Ok(())
    }

    /// `histograms/NAME.hdr` (folder 0700, files 0600, each atomically), then `timing.csv`.
    fn finish(self, dir: &Path) -> Result<(), WriteError> {
        let path = partial_path(dir, TIMING_CSV);
        self.csv
            .finish()
            .and_then(|w| w.into_inner().map_err(|e| e.into_error()))
            .and_then(|w| w.into_file()?.0.sync_all())
            .map_err(write_err(&path, "writing"))?;
        let hdr_dir = dir.join(HISTOGRAMS_DIR);
        DirBuilder::new()
            .mode(0o700)
            .create(&hdr_dir)
            .map_err(write_err(&hdr_dir, "creating the folder"))?;
        for (name, h) in self.hist.named() {
            write_file(&hdr_dir, &format!("{name}{HDR_SUFFIX}"), &to_hdr(h))?;
        }
        commit(dir, TIMING_CSV)
    }
}

impl RunOutput {
    /// Creates the folder and `log.csv.partial` for a run of `planned` ticks of `dt` s.
    pub fn create(plan: &OutPlan, dt: f64, planned: u64) -> Result<Self> {
        Self::create_in(plan.create()?, dt, planned)
    }

    /// Starts `log.csv.partial` in `dir`, a folder the caller has prepared.
    pub fn create_in(dir: PathBuf, dt: f64, planned: u64) -> Result<Self> {
        let (path, file) = create_partial(&dir, "log.csv")?;
        let log = LogWriter::new(BufWriter::with_capacity(1 << 16, Writeback::new(file)))
            .map_err(write_err(&path, "writing"))?;
        Ok(Self {
            dir,
            log,
            metrics: Accumulator::new(dt, planned),
            timing: None,
            info: None,
            mcap: None,
        })
    }

    /// Also writes `run.mcap` (every row as it is pushed; renamed at the end, before
    /// `log.csv`), for Foxglove and the MCAP tools.
    pub fn with_mcap(&mut self, options: &McapOptions) -> Result<(), WriteError> {
        let (path, file) = create_partial(&self.dir, RUN_MCAP)?;
        let log = McapLog::new(BufWriter::with_capacity(1 << 16, file), options)
            .map_err(|e| write_err(&path, "writing")(e.into_io()))?;
        self.mcap = Some(log);
        Ok(())
    }

    /// Makes the folder describe itself: `scenario.toml` (the scenario file as it was read,
    /// byte for byte) when there is one, and `run.json`, written now (so that even a run that
    /// is killed says what it was) and again by [`RunOutput::finish`] with the timeline.
    pub fn describe(&mut self, info: RunInfo, scenario_text: Option<&str>) -> Result<()> {
        describe_dir(&self.dir, &info, scenario_text)?;
        self.info = Some(info);
        Ok(())
    }

    /// `run.json` as it stands, to add what is known only later (the session id).
    pub fn info_mut(&mut self) -> Option<&mut RunInfo> {
        self.info.as_mut()
    }

    /// The run's folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Appends a row to the log and the metrics, and its timing (if it has one) to
    /// `timing.csv`, which the first such row creates.
    pub fn push(&mut self, r: &TickRecord) -> Result<(), WriteError> {
        if let Err(source) = self.log.row(r) {
            return Err(self.log_error(source));
        }
        self.metrics.push(r);
        if let Some(m) = &mut self.mcap {
            m.push(r).map_err(|e| {
                write_err(&partial_path(&self.dir, RUN_MCAP), "writing")(e.into_io())
            })?;
        }
        if let Some(t) = &r.timing {
            let out = match &mut self.timing {
                Some(o) => o,
                None => self.timing.insert(TimingOutput::create(&self.dir)?),
            };
            out.push(&self.dir, t)?;
        }
        Ok(())
    }

    fn log_error(&self, cause: io::Error) -> WriteError {
        log_write_error(&self.dir, cause)
    }

    /// Rows written.
    pub fn rows(&self) -> u64 {
        self.log.rows()
    }

    /// Finishes the run's files: `timing.csv` and the histograms (if rows had timing),
    /// `timing` (if any), `metrics.json` (marked incomplete unless `complete`) and `run.json`
    /// with the controller timeline (its swaps and restarts from `timing`), then `log.csv`
    /// last. Returns the metrics.
    pub fn finish(
        self,
        scenario: &str,
        complete: bool,
        timing: Option<&Timing>,
    ) -> Result<Option<Metrics>> {
        let Self {
            dir,
            log,
            mut metrics,
            timing: timing_rows,
            info,
            mcap,
        } = self;
        let file = match log.finish() {
            Ok(w) => w.into_inner().map_err(|e| e.into_error()),
            Err(e) => Err(e),
        };
        let synced = file.and_then(|w| w.into_file()?.0.sync_all());
        if let Err(cause) = synced {
            return Err(log_write_error(&dir, cause).into());
        }
        if metrics.needs_retail() {
            let path = partial_path(&dir, "log.csv");
            let file = File::open(&path).map_err(write_err(&path, "reading back"))?;
            metrics
                .retail(read_rows(BufReader::with_capacity(1 << 16, file)))
                .with_context(|| format!("{}: reading back", path.display()))?;
        }
        if let Some(t) = timing_rows {
            t.finish(&dir)?;
        }
        if let Some(t) = timing {
            write_json(&dir.join("timing.json"), t)?;
        }
        let stretches = metrics.stretches().to_vec();
        let m = metrics.finish(scenario, complete);
        if let Some(m) = &m {
            write_json(&dir.join("metrics.json"), m)?;
        }
        if let Some(m) = mcap {
            finish_mcap_as(&dir, RUN_MCAP, m)?;
        }
        if let Some(mut info) = info {
            let events = timing.map(|t| {
                (
                    t.swaps.as_slice(),
                    t.restarts.as_slice(),
                    t.failovers.as_slice(),
                )
            });
            info.controller_timeline = timeline(&stretches, events);
            write_json(&dir.join(RUN_JSON), &info)?;
        }
        commit(&dir, "log.csv")?;
        Ok(m)
    }
}
