//! The supervisor of one run: what it holds while the run lasts. Its behaviour is split by
//! concern over the files beside it (`processes`, `swap_server`, `restart`, `ashore`,
//! `progress`, `bridge`), each an `impl Supervisor`; the supervision loop is `mod.rs`'s.

use asv_ipc::samples::{ControlSample, ReadySample, RecorderProgress, SwapReply, SwapRequest};
use asv_ipc::Session;

use super::epochs::Epoch;
use super::guard::RunGuard;
use super::joins::Joined;
use super::liveness::Liveness;
use super::options::RunOptions;
use super::pending::Pending;
use super::policy::Restarts;
use asv_run_folder::timing_json::{FailoverRecord, RestartRecord, StartupMs};

/// The supervisor of one run.
pub(super) struct Supervisor<'a> {
    pub(super) opts: &'a RunOptions,
    pub(super) prefix: &'a str,
    pub(super) session: &'a Session,
    pub(super) guard: &'a mut RunGuard,
    /// The arguments every loop process gets.
    pub(super) common: Vec<String>,
    pub(super) epochs: Vec<Epoch>,
    pub(super) pending: Option<Pending>,
    /// Swap candidates given up on: killed, never restarted, never counted as failures.
    pub(super) refused: Vec<u32>,
    /// Controller epochs that exited with code 0, judged at the next poll (after the states
    /// in flight, which may say the run is over or the epoch superseded, are read).
    pub(super) clean_exits: Vec<u32>,
    /// The plant's final state has been received: the run is over for the controllers.
    pub(super) final_seen: bool,
    /// States received so far, and as of the last look at the children: in lockstep the
    /// plant may run far ahead of the recorder, and a clean exit is judged only once the
    /// states have caught up (stopped arriving).
    pub(super) states_seen: u64,
    pub(super) states_at_last_check: u64,
    /// `(k, epoch)` of the newest state received: the epoch the plant asks a command of.
    pub(super) newest_state: Option<(u64, u32)>,
    pub(super) restarts: Vec<RestartRecord>,
    pub(super) policy: Restarts,
    /// Remote controllers granted an epoch (`asv join`).
    pub(super) joined: Vec<Joined>,
    /// The local fallback shadowing a remote controller in command, if started.
    pub(super) fallback: Option<u32>,
    pub(super) failovers: Vec<FailoverRecord>,
    pub(super) ready: Vec<ReadySample>,
    /// When each process last showed it is alive (a command, a tick or a heartbeat).
    pub(super) alive: Liveness,
    pub(super) tx_control: asv_ipc::Sender<ControlSample>,
    /// Lockstep: the recorder's drain mark, for the plant's back-pressure.
    pub(super) tx_recorder: asv_ipc::Sender<RecorderProgress>,
    pub(super) rx_ready: asv_ipc::Receiver<ReadySample>,
    pub(super) rx_swap: asv_ipc::Poller<SwapRequest>,
    pub(super) tx_swap: asv_ipc::Sender<SwapReply>,
    /// Tick 0's absolute time, once started.
    pub(super) t0: Option<u64>,
    /// The machine's CPU times at tick 0, for the steal over the run.
    pub(super) cpu_at_t0: Option<crate::host::CpuTimes>,
    /// When `asv run` began the run (CLOCK_MONOTONIC ns), and where the time until tick 0
    /// went.
    pub(super) t_run: u64,
    pub(super) startup: StartupMs,
}
