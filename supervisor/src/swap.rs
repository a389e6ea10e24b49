//! `asv swap`: asks a running supervisor, over its run's iceoryx2 services, to replace the
//! active controller, and waits for the answer.

use std::path::Path;
use std::time::Duration;

use anyhow::{anyhow, Result};
use asv_controller::ControllerKind;
use asv_ipc::samples::{SwapReply, SwapRequest, SWAP_TEXT_LEN};
use asv_ipc::{monotonic_ns, Session};

use crate::output::BadInput;
use crate::wire::kind_to_wire;

/// The outcome of a swap.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Swapped {
    /// Epoch of the new controller.
    pub epoch: u32,
    /// Its first tick.
    pub tick: u64,
    /// The supervisor's words.
    pub message: String,
}

fn put(dst: &mut [u8; SWAP_TEXT_LEN], text: &str, what: &str) -> Result<u32> {
    let b = text.as_bytes();
    if b.len() > SWAP_TEXT_LEN {
        return Err(BadInput(format!("{what}: path longer than {SWAP_TEXT_LEN} bytes")).into());
    }
    dst[..b.len()].copy_from_slice(b);
    Ok(b.len() as u32)
}

/// Requests the swap from run `run` and waits up to `timeout` for the reply.
pub fn request_swap(
    run: &str,
    kind: ControllerKind,
    bin: Option<&Path>,
    scenario: Option<&Path>,
    timeout: Duration,
) -> Result<Swapped> {
    let session = Session::open(run, &format!("swap-{}", std::process::id()))?;
    let replies = session.receiver::<SwapReply>()?;
    let requests = session.sender::<SwapRequest>()?;
    let mut req = SwapRequest {
        id: monotonic_ns() ^ u64::from(std::process::id()),
        kind: kind_to_wire(kind),
        ..SwapRequest::default()
    };
    if let Some(b) = bin {
        let abs = std::fs::canonicalize(b)
            .map_err(|e| BadInput(format!("--bin {}: {e}", b.display())))?;
        req.bin_len = put(&mut req.bin, &abs.display().to_string(), "--bin")?;
    }
    if let Some(s) = scenario {
        crate::scenario::Scenario::load(s).map_err(BadInput::from)?;
        let abs = std::fs::canonicalize(s)
            .map_err(|e| BadInput(format!("--scenario {}: {e}", s.display())))?;
        req.scenario_len = put(&mut req.scenario, &abs.display().to_string(), "--scenario")?;
    }
    // The supervisor's poller sees the request at its next drain (every 10 ms).
    requests.send(req)?;
    let give_up = monotonic_ns() + timeout.as_nanos() as u64;
    loop {
        match replies.recv_until_ns(give_up.min(monotonic_ns() + 50_000_000))? {
            Some(r) if r.id == req.id => {
                let n = (r.message_len as usize).min(r.message.len());
                let message = String::from_utf8_lossy(&r.message[..n]).to_string();
                return if r.status == 0 {
                    Ok(Swapped {
                        epoch: r.epoch,
                        tick: r.tick,
                        message,
                    })
                } else {
                    Err(anyhow!("swap refused: {message}"))
                };
            }
            Some(_) => {}
            None => {
                if monotonic_ns() >= give_up {
                    return Err(anyhow!("no answer from run {run} within {timeout:?}"));
                }
            }
        }
    }
}
