//! `asv join`: a controller on this host for a run on another (docs/remote.md).
//!
//! It starts `asv-bridge shore` towards the vessel's `asv run --remote`, which mirrors the
//! run into an iceoryx2 run of this host; asks the vessel's supervisor, through the bridge,
//! for an epoch (a [`SwapRequest::JOIN`]); and starts the controller on that epoch, exactly
//! as a local supervisor starts a standby. The controller shadows the loop until `asv swap
//! --remote NAME` hands it the loop. When it ends before the run does (it failed, or it was
//! superseded by a failover to the vessel's fallback), `asv join` asks for a new epoch and
//! starts it again as a standby, under the scenario's restart limit.

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use asv_controller::ControllerKind;
use asv_ipc::samples::{SwapRequest, SWAP_TEXT_LEN};
use asv_ipc::{monotonic_ns, termination_requested};

use crate::live::children::{self, Child, Exit, Program, Role};
use crate::live::registry::{self, SessionInfo};
use crate::live::run::policy::RestartPolicy;
use crate::output::{BadInput, Interrupted};
use asv_node::scenario::Scenario;

/// How long the bridge has to reach the vessel and say `ready` (it tries for 10 s).
const BRIDGE_READY_WITHIN: Duration = Duration::from_secs(20);
/// How long a join may take to be answered (the bridge gives the vessel 20 s).
const JOIN_ANSWER_WITHIN: Duration = Duration::from_secs(25);
/// How often the controller and the bridge are looked at.
const POLL: Duration = Duration::from_millis(20);
/// How long the controller and the bridge have to leave after SIGTERM.
const LEAVING_GRACE: Duration = Duration::from_secs(1);
/// Lines read from the bridge's stdout (it prints two: `ready`, `final`).
const MAX_BRIDGE_LINES: usize = 16;

/// What `asv join` is asked to do.
#[derive(Debug, Clone)]
pub struct JoinOptions {
    /// The vessel's endpoint, `tcp/ADDR:PORT`.
    pub endpoint: String,
    /// The run id (normalised).
    pub run: String,
    /// The credentials file for the link.
    pub credentials: Option<PathBuf>,
    /// The name `asv swap --remote NAME` hands the loop to.
    pub name: String,
    /// A built-in law (`--kind` for the controller binary).
    pub kind: Option<ControllerKind>,
    /// Another controller binary (a user's own), absolute.
    pub controller_bin: Option<PathBuf>,
    /// Where `asv-controller` is.
    pub bin_dir: PathBuf,
    /// `asv-bridge`.
    pub bridge: Program,
}

/// The running bridge and controller, and what this host holds of the run; dropping it
/// stops both and removes the files.
struct Joining {
    prefix: String,
    bridge: Child,
    lines: Receiver<String>,
    controller: Option<Child>,
    registry: Option<PathBuf>,
    /// This process's private folder for the fetched scenario.
    dir: PathBuf,
}

impl Drop for Joining {
    fn drop(&mut self) {
        if let Some(c) = &mut self.controller {
            c.stop(LEAVING_GRACE);
        }
        self.bridge.stop(LEAVING_GRACE);
        if let Some(r) = &self.registry {
            let _ = std::fs::remove_file(r);
        }
        let _ = asv_ipc::cleanup_dead_nodes(&self.prefix);
        let _ = asv_ipc::remove_prefix_files(&self.prefix);
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Joins the run and keeps a controller in it until the run ends (`Ok`), or a signal
/// (`Interrupted`). `say` gets each line for the user.
pub fn join(opts: &JoinOptions, say: &mut dyn FnMut(&str)) -> Result<()> {
    // On one machine (tests, a demo) the vessel's run already has the run id as its
    // prefix: this host's mirror gets a prefix of its own and no registry entry.
    let here = registry::list().is_ok_and(|l| l.iter().any(|s| s.run == opts.run));
    let prefix = match here {
        true => asv_ipc::unique_prefix(registry::RUN_TAG),
        false => opts.run.clone(),
    };
    // In the user's private registry folder (0700), one folder per process.
    let dir = registry::dir()?.join(format!("join-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    asv_ipc::ensure_private_dir(&dir)
        .with_context(|| format!("{}: creating a private folder", dir.display()))?;
    let scenario_file = dir.join("scenario.toml");
    let (bridge, lines) = start_bridge(opts, &prefix, &scenario_file)?;
    let mut j = Joining {
        prefix,
        bridge,
        lines,
        controller: None,
        registry: None,
        dir,
    };
    j.wait_ready()?;
    let scenario =
        Scenario::load(&scenario_file).map_err(|e| anyhow!("the vessel's scenario: {e}"))?;
    if !here {
        j.registry = registry::register(&j.prefix, &scenario, &opts.name, false)
            .map_err(|e| tracing::warn!("not listed by asv status: {e}"))
            .ok();
    }
    let rt = &scenario.realtime;
    let mut policy =
        RestartPolicy::new(rt.max_restarts, Duration::from_secs_f64(rt.restart_window));
    let mut final_seen = false;
    loop {
        let (epoch, lockstep) = j.request_epoch(opts)?;
        let args = controller_args(&j.prefix, &scenario_file, &scenario, epoch, lockstep, opts);
        j.controller = Some(match &opts.controller_bin {
            Some(b) => children::spawn_binary(b, Role::Controller, epoch, &args)?,
            None => children::spawn(&opts.bin_dir, Role::Controller, epoch, &args)?,
        });
        if let Some(r) = &j.registry {
            let _ = registry::update_controller(r, &format!("{}#{epoch}", opts.name));
        }
        // Epoch 1 is the first controller of a run that waited for it (--wait-for-join).
        say(&match epoch {
            1 => format!("{}#1 joined run {} and commands it from tick 0", opts.name, opts.run),
            _ => format!(
                "{}#{epoch} joined run {} and shadows it; hand it the loop with: asv swap --run {} --remote {}",
                opts.name, opts.run, opts.run, opts.name
            ),
        });
        match j.watch(&mut final_seen)? {
            Watched::RunOver => return Ok(()),
            Watched::ControllerEnded(exit) => {
                let why = format!("{}#{epoch} ended with {exit}", opts.name);
                match policy.on_failure(monotonic_ns()) {
                    Ok(backoff) => {
                        say(&format!("{why}; joining again as a standby"));
                        std::thread::sleep(backoff);
                    }
                    Err(limit) => return Err(anyhow!("{why}; not started again: {limit}")),
                }
            }
        }
    }
}

/// Starts `asv-bridge shore`, its stdout read line by line on a thread of its own.
fn start_bridge(
    opts: &JoinOptions,
    prefix: &str,
    scenario_file: &Path,
) -> Result<(Child, Receiver<String>)> {
    let mut args = vec![
        "shore".to_string(),
        "--run".into(),
        opts.run.clone(),
        "--prefix".into(),
        prefix.to_string(),
        "--connect".into(),
        opts.endpoint.clone(),
        "--scenario-out".into(),
        scenario_file.display().to_string(),
    ];
    if let Some(c) = &opts.credentials {
        args.extend(["--credentials".into(), c.display().to_string()]);
    }
    let (child, stdout) = children::spawn_program_piped(&opts.bridge, Role::Bridge, 0, &args)?;
    let (tx, rx) = std::sync::mpsc::sync_channel(MAX_BRIDGE_LINES);
    std::thread::spawn(move || {
        let lines = std::io::BufReader::new(stdout).lines();
        for line in lines.map_while(Result::ok).take(MAX_BRIDGE_LINES) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    Ok((child, rx))
}

/// What ended a watch of the controller.
enum Watched {
    RunOver,
    ControllerEnded(Exit),
}

impl Joining {
    /// Waits for the bridge's `ready`.
    fn wait_ready(&mut self) -> Result<()> {
        let give_up = monotonic_ns() + BRIDGE_READY_WITHIN.as_nanos() as u64;
        loop {
            match self.lines.recv_timeout(POLL) {
                Ok(l) if l == "ready" => return Ok(()),
                Ok(_) | Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => {}
            }
            if let Some(exit) = self.bridge.poll() {
                let why =
                    format!("asv-bridge could not join the run ({exit}); its message is above");
                return Err(
                    match exit == Exit::Code(asv_node::args::EXIT_BAD_INPUT.into()) {
                        true => BadInput(why).into(),
                        false => anyhow!(why),
                    },
                );
            }
            if termination_requested() {
                return Err(Interrupted("interrupted while joining".into()).into());
            }
            if monotonic_ns() > give_up {
                return Err(anyhow!(
                    "asv-bridge did not reach {} within {} s",
                    "the vessel",
                    BRIDGE_READY_WITHIN.as_secs()
                ));
            }
        }
    }

    /// Asks the vessel's supervisor for an epoch: `(epoch, lockstep)`.
    fn request_epoch(&self, opts: &JoinOptions) -> Result<(u32, bool)> {
        let session = SessionInfo::for_this_process(&self.prefix, "", &opts.name)
            .ok_or_else(|| anyhow!("cannot read this process's /proc entry"))?;
        let req = join_request(&opts.name)?;
        let done = crate::live::swap::request_swap(&session, req, JOIN_ANSWER_WITHIN)
            .map_err(|e| anyhow!("joining run {}: {e:#}", opts.run))?;
        Ok((done.epoch, done.tick == 1))
    }

    /// Watches the controller until it ends or the run does.
    fn watch(&mut self, final_seen: &mut bool) -> Result<Watched> {
        loop {
            while let Ok(l) = self.lines.try_recv() {
                *final_seen |= l == "final";
            }
            if termination_requested() {
                return Err(Interrupted("interrupted (SIGINT/SIGTERM)".into()).into());
            }
            if let Some(exit) = self.bridge.poll() {
                return match (*final_seen, exit) {
                    (true, _) | (_, Exit::Code(0)) => Ok(Watched::RunOver),
                    _ => Err(anyhow!(
                        "asv-bridge ended with {exit}; its message is above"
                    )),
                };
            }
            let ended = self.controller.as_mut().and_then(|c| c.poll());
            if let Some(exit) = ended {
                self.controller = None;
                if *final_seen {
                    // The run is over: the bridge leaves two seconds after the final state.
                    self.bridge.stop(Duration::from_secs(5));
                    return Ok(Watched::RunOver);
                }
                return Ok(Watched::ControllerEnded(exit));
            }
            std::thread::sleep(POLL);
        }
    }
}

/// A JOIN request naming `name`.
pub fn join_request(name: &str) -> Result<SwapRequest> {
    named_request(SwapRequest::JOIN, name)
}

/// A REMOTE request: hand the loop to the joined controller `name` (`asv swap --remote`).
pub fn remote_swap_request(name: &str) -> Result<SwapRequest> {
    named_request(SwapRequest::REMOTE, name)
}

fn named_request(mode: u32, name: &str) -> Result<SwapRequest> {
    if !asv_controller::is_valid_name(name) || name.len() > SWAP_TEXT_LEN {
        return Err(BadInput(format!(
            "{name:?} is not a controller name (1-{} of A-Z a-z 0-9 _ . -)",
            asv_controller::MAX_NAME_LEN
        ))
        .into());
    }
    let mut req = SwapRequest {
        id: monotonic_ns() ^ u64::from(std::process::id()),
        mode,
        ..SwapRequest::default()
    };
    req.bin[..name.len()].copy_from_slice(name.as_bytes());
    req.bin_len = name.len() as u32;
    Ok(req)
}

/// The controller's arguments, as a local supervisor gives a standby's.
fn controller_args(
    prefix: &str,
    scenario_file: &Path,
    scenario: &Scenario,
    epoch: u32,
    lockstep: bool,
    opts: &JoinOptions,
) -> Vec<String> {
    let mut a = vec![
        "--prefix".to_string(),
        prefix.to_string(),
        "--scenario".into(),
        scenario_file.display().to_string(),
        "--duration".into(),
        format!("{}", scenario.duration),
        "--epoch".into(),
        epoch.to_string(),
    ];
    if lockstep {
        a.push("--lockstep".into());
    }
    if let Some(kind) = opts.kind {
        a.extend(["--kind".to_string(), kind.name().to_string()]);
    }
    a
}
