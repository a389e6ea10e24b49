//! `asv-controller`: one controller instance (PID or Fuzzy-PID, with an epoch). Holding
//! `state_k` and `ref_k` of the same tick it publishes `cmd_k`, with its gains and hand-over
//! state. Started by `asv run`.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{bail, Result};
use asv::node::{apply_rt_priority, die_with_parent, Handshake, NodeArgs};
use asv::tick::{Clock, MonotonicClock, TickSchedule};
use asv::wire::command_to_wire;
use asv_controller::ControllerKind;
use asv_ipc::samples::{CommandSample, ReadySample, ReferenceSample, StateSample};
use asv_ipc::{monotonic_ns, termination_requested, Receiver, Session};
use clap::Parser;

/// Run control (stop) is looked at every this many ticks, not every tick: it is a port
/// access the tick path can do without.
const CONTROL_CHECK_TICKS: u64 = 16;

/// References are kept in a ring of this many ticks (the reference runs at most
/// `asv::node::REFERENCE_LOOKAHEAD` ticks ahead).
const RING: usize = 4096;

#[derive(Debug, Parser)]
#[command(
    name = "asv-controller",
    about = "ASV controller process (started by `asv run`)"
)]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    /// Controller kind: pid or fuzzy-pid.
    #[arg(long)]
    kind: String,
    /// Epoch of this instance (1 for the first; every swap or restart adds one).
    #[arg(long, default_value_t = 1)]
    epoch: u32,
    /// Realtime: wake this many µs before each tick and poll for the state. More than the
    /// plant's own early wake-up plus the timer's usual lateness, so that the controller is
    /// already polling when the state comes (about 10 % of a core at 10 ms ticks).
    #[arg(long, default_value_t = 1000)]
    wake_early_us: u64,
}

fn main() -> ExitCode {
    asv::node::init_process_tracing();
    die_with_parent();
    let args = Args::parse();
    asv::node::exit_code(run(&args), "asv-controller")
}

/// References received so far, by tick.
struct RefRing {
    slots: Vec<ReferenceSample>,
}

impl RefRing {
    fn new() -> Self {
        Self {
            slots: vec![
                ReferenceSample {
                    k: u64::MAX,
                    ..Default::default()
                };
                RING
            ],
        }
    }
    fn insert(&mut self, r: ReferenceSample) {
        let i = (r.k % RING as u64) as usize;
        self.slots[i] = r;
    }
    fn get(&self, k: u64) -> Option<&ReferenceSample> {
        let r = &self.slots[(k % RING as u64) as usize];
        (r.k == k).then_some(r)
    }
}

fn run(args: &Args) -> Result<()> {
    let scenario = args.node.load_scenario()?;
    let kind = ControllerKind::from_name(&args.kind).ok_or_else(|| {
        asv::output::BadInput(format!("--kind: unknown controller {}", args.kind))
    })?;
    let session = Session::open(&args.node.prefix, &format!("controller-{}", args.epoch))?;
    let states = session.receiver::<StateSample>()?;
    let references = session
        .receiver_with_buffer::<ReferenceSample>(2 * asv::node::REFERENCE_LOOKAHEAD as usize)?;
    let commands = session.sender::<CommandSample>()?;
    let hs = Handshake::open(&session, ReadySample::CONTROLLER, args.epoch)?;
    apply_rt_priority(args.node.rt_priority, "controller");

    let mut controller = scenario.controller(kind);
    let mut refs = RefRing::new();
    let t0 = hs.wait_for_start(Duration::from_secs(30))?;
    let clock = MonotonicClock;
    let schedule = TickSchedule::new(t0, scenario.dt, scenario.realtime.command_deadline);
    let wake_early_ns = args.node.spin_ns(args.wake_early_us * 1_000);
    let watchdog_ns = args.node.watchdog_ns();
    let mut next_k = 0u64;
    loop {
        if !args.node.lockstep {
            // Every process knows the schedule: wake just before t_k and poll, instead of
            // being woken from sleep by the plant's notification.
            clock.sleep_until_ns(schedule.tick_start_ns(next_k).saturating_sub(wake_early_ns));
        }
        let state = wait_state(&states, args, &schedule, next_k, watchdog_ns)?;
        let t_receive_state = monotonic_ns();
        if state.is_final() {
            tracing::info!(epoch = args.epoch, "final state received; controller done");
            return Ok(());
        }
        let k = state.k;
        if k % CONTROL_CHECK_TICKS == 0 && hs.stop_requested(|_| {})? {
            tracing::info!(epoch = args.epoch, "stopped by the supervisor");
            return Ok(());
        }
        // The reference runs ahead in batches: look at the port only when the ring lacks ref_k.
        let reference = match refs.get(k) {
            Some(r) => *r,
            None => {
                references.drain(&mut |r| refs.insert(r))?;
                match refs.get(k) {
                    Some(r) => *r,
                    None => wait_reference(&references, &mut refs, k, watchdog_ns)?,
                }
            }
        };
        let t_receive = monotonic_ns().max(t_receive_state);
        let cmd = controller.step(&reference.eta_ref, &state.eta);
        let mut sample = command_to_wire(k, args.epoch, kind, &cmd, controller.state(), t_receive);
        sample.t_publish_ns = monotonic_ns();
        commands.send(sample)?;
        next_k = k + 1;
    }
}

/// Waits for the next state: lockstep spins 50 µs then blocks; realtime polls from just
/// before `t_k` for up to a tick, then blocks. Gives up after the watchdog's silence.
fn wait_state(
    states: &Receiver<StateSample>,
    args: &Args,
    schedule: &TickSchedule,
    k: u64,
    watchdog_ns: u64,
) -> Result<StateSample> {
    let start = monotonic_ns();
    let spin_until = if args.node.no_spin {
        0
    } else if args.node.lockstep {
        start + 50_000
    } else {
        schedule.tick_start_ns(k) + schedule.period_ns / 2
    };
    let give_up = start + watchdog_ns;
    loop {
        let slice = give_up.min(monotonic_ns() + 50_000_000);
        if let Some(s) = states.recv_spin_until_ns(spin_until, slice)? {
            return Ok(s);
        }
        if termination_requested() {
            bail!("terminated while waiting for state_{k}");
        }
        if monotonic_ns() >= give_up && args.node.lockstep {
            bail!(
                "watchdog: no state for tick {k} within {:.1} s; the plant is gone",
                watchdog_ns as f64 / 1e9
            );
        }
    }
}

fn wait_reference(
    references: &Receiver<ReferenceSample>,
    refs: &mut RefRing,
    k: u64,
    watchdog_ns: u64,
) -> Result<ReferenceSample> {
    let give_up = monotonic_ns() + watchdog_ns;
    loop {
        let slice = give_up.min(monotonic_ns() + 50_000_000);
        if let Some(r) = references.recv_spin_until_ns(monotonic_ns() + 20_000, slice)? {
            refs.insert(r);
            references.drain(&mut |r| refs.insert(r))?;
            if let Some(r) = refs.get(k) {
                return Ok(*r);
            }
        }
        if termination_requested() {
            bail!("terminated while waiting for ref_{k}");
        }
        if monotonic_ns() >= give_up {
            bail!("watchdog: no reference for tick {k}; the reference generator is gone");
        }
    }
}
