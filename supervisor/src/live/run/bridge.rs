//! Starting the run's Zenoh bridge (`asv run --remote`) and reading its counters back.

use anyhow::Result;

use super::remote::stats_path;
use super::supervisor::Supervisor;
use crate::live::children::{self, Role};

impl Supervisor<'_> {
    /// Starts the bridge (`asv run --remote`); nothing without `--remote`.
    pub(super) fn spawn_bridge(&mut self) -> Result<()> {
        let Some(remote) = &self.opts.remote else {
            return Ok(());
        };
        let mut args = vec![
            "vessel".to_string(),
            "--run".into(),
            self.prefix.to_string(),
            "--prefix".into(),
            self.prefix.to_string(),
            "--listen".into(),
            remote.listen.clone(),
            "--scenario".into(),
            self.opts.scenario.source.display().to_string(),
        ];
        if let Some(c) = &remote.credentials {
            args.extend(["--credentials".into(), c.display().to_string()]);
        }
        if let Some(p) = stats_path(self.prefix) {
            args.extend(["--stats".into(), p.display().to_string()]);
        }
        let child = children::spawn_program(&remote.bridge, Role::Bridge, 0, &args)?;
        self.guard.children.push(child);
        Ok(())
    }
}
