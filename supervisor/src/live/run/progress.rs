//! What a person watching sees: the session line, the progress bar with the active controller,
//! and the once-a-second status (skipped ticks warned about, memory sampled).

use std::time::Duration;

use asv_ipc::monotonic_ns;

use super::liveness::Health;
use super::supervisor::Supervisor;

/// How often the status is brought up to date: often enough to watch, rarely enough that a
/// warning cannot flood a stderr pipe nobody drains quickly.
const REPORT_PERIOD: Duration = Duration::from_secs(1);

/// The progress bar, if shown, and when the next status is due.
pub(super) struct Progress {
    bar: Option<indicatif::ProgressBar>,
    next_report_ns: u64,
}

impl Progress {
    /// A bar over `ticks` on stderr if `show`; the first status is due in one period.
    pub(super) fn new(show: bool, ticks: u64) -> Self {
        let bar = show.then(|| {
            let pb = indicatif::ProgressBar::new(ticks);
            pb.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] {pos}/{len} ticks {msg}",
                )
                .expect("static template is valid")
                .progress_chars("=> "),
            );
            pb
        });
        // Every child's line and the supervisor's own come above the bar, not through it.
        crate::live::console::set_bar(bar.clone());
        Self {
            bar,
            next_report_ns: monotonic_ns() + REPORT_PERIOD.as_nanos() as u64,
        }
    }

    /// Removes the bar from the terminal.
    pub(super) fn finish(self) {
        crate::live::console::set_bar(None);
        if let Some(pb) = self.bar {
            pb.finish_and_clear();
        }
    }
}

impl Supervisor<'_> {
    /// Once a period: warns about ticks the plant skipped, samples the children's memory and
    /// moves the bar to `applied` ticks.
    pub(super) fn report_status(
        &mut self,
        progress: &mut Progress,
        health: &mut Health,
        applied: u64,
    ) {
        let now = monotonic_ns();
        if now < progress.next_report_ns {
            return;
        }
        progress.next_report_ns = now + REPORT_PERIOD.as_nanos() as u64;
        if let Some((first, last, n)) = health.take_skipped() {
            tracing::warn!(
                "the plant fell behind its schedule (stopped, or starved of CPU): skipped {n} ticks between {first} and {last} under the failsafe"
            );
        }
        for c in &mut self.guard.children {
            c.sample_memory();
        }
        if let Some(entry) = &self.guard.registry {
            let active = health.active_epoch();
            let label = self.name_of(active).map(|name| format!("{name}#{active}"));
            let out = self.opts.out_dir.get().cloned();
            let controllers = self.roster(active, applied);
            let (misses, p99) = (health.misses(), health.wake_p99_us());
            // asv status only: a failed update leaves the previous figures.
            let _ = crate::live::registry::update(entry, |i| {
                i.tick = applied;
                i.deadline_misses = misses;
                i.wake_p99_us = p99;
                i.out = out;
                i.controllers = controllers;
                if let Some(l) = label {
                    i.controller = l;
                }
            });
        }
        if let Some(pb) = &progress.bar {
            pb.set_position(applied);
            let p99 = health.wake_p99_us();
            let active = health.active_epoch();
            let label = self
                .name_of(active)
                .map_or(String::new(), |name| format!("{name}#{active}"));
            pb.set_message(format!(
                "{label}, wake p99 {p99:.0} µs, misses {}",
                health.misses()
            ));
        }
    }
}
