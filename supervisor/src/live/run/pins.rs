//! Where the loop processes run and how the controller waits: `asv run --cpu` and
//! `--controller-wait`, parsed, checked against the CPUs this process may use, and turned
//! into each process's arguments.

use crate::live::children::Role;
use asv_run_folder::timing_json::PerProcess;

/// The roles `--cpu` pins, in the order the supervisor names them.
const CPU_ROLES: [&str; 4] = ["plant", "controller", "reference", "supervisor"];

/// `--cpu plant=0,controller=1`: the CPU each role runs on (`None`: wherever the OS puts it).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CpuPins {
    /// The CPU per role.
    pub roles: PerProcess<Option<usize>>,
    /// The CPUs the supervisor may run on before it pins itself: what an unpinned process
    /// gets back (it would inherit the supervisor's pin otherwise).
    pub(super) allowed: Vec<usize>,
}

/// Why a `--cpu` value is refused (shown after `--cpu: `).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CpuPinsError {
    /// Not `ROLE=CPU`.
    #[error("`{0}`: expected ROLE=CPU, e.g. plant=0,controller=1")]
    Malformed(String),
    /// Not a role of the run.
    #[error("unknown role `{0}` (plant, controller, reference or supervisor)")]
    UnknownRole(String),
    /// A role given twice.
    #[error("{0} is given twice")]
    Duplicate(&'static str),
    /// A CPU the process may not run on.
    #[error("CPU {cpu} is not one this process may run on (allowed: {allowed})")]
    NotAllowed { cpu: usize, allowed: String },
}

impl CpuPins {
    /// Parses `ROLE=CPU[,ROLE=CPU…]` against the CPUs `allowed` (ascending).
    pub fn parse(text: &str, allowed: &[usize]) -> Result<Self, CpuPinsError> {
        let mut roles = PerProcess::<Option<usize>>::default();
        for item in text.split(',') {
            let item = item.trim();
            let (role, cpu) = item
                .split_once('=')
                .ok_or_else(|| CpuPinsError::Malformed(item.to_string()))?;
            let cpu: usize = cpu
                .trim()
                .parse()
                .map_err(|_| CpuPinsError::Malformed(item.to_string()))?;
            let role = role.trim();
            let (name, slot) = match role {
                "plant" => (CPU_ROLES[0], &mut roles.plant),
                "controller" => (CPU_ROLES[1], &mut roles.controller),
                "reference" => (CPU_ROLES[2], &mut roles.reference),
                "supervisor" => (CPU_ROLES[3], &mut roles.supervisor),
                _ => return Err(CpuPinsError::UnknownRole(role.to_string())),
            };
            if slot.is_some() {
                return Err(CpuPinsError::Duplicate(name));
            }
            if !allowed.contains(&cpu) {
                return Err(CpuPinsError::NotAllowed {
                    cpu,
                    allowed: cpu_list(allowed),
                });
            }
            *slot = Some(cpu);
        }
        Ok(Self {
            roles,
            allowed: allowed.to_vec(),
        })
    }

    /// The node argument for a process of `role`: its own CPU, or back to every allowed CPU
    /// when the supervisor pinned itself; nothing otherwise.
    pub(super) fn args_for(&self, role: Role) -> Vec<String> {
        let own = match role {
            Role::Plant => self.roles.plant,
            Role::Controller => self.roles.controller,
            Role::Reference => self.roles.reference,
            // Not a node: it takes no --cpu (and is never pinned).
            Role::Bridge => return Vec::new(),
        };
        let list = match (own, self.roles.supervisor) {
            (Some(c), _) => c.to_string(),
            (None, Some(_)) => cpu_list(&self.allowed),
            (None, None) => return Vec::new(),
        };
        vec!["--cpu".into(), list]
    }
}

/// `0,1,2` for a node's `--cpu`, and for messages.
fn cpu_list(cpus: &[usize]) -> String {
    cpus.iter()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// Where the loop processes run and how the controller waits (`asv run --cpu`,
/// `--controller-wait`); the default leaves both to the OS and the controller.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tuning {
    /// CPU pins per role.
    pub cpu: CpuPins,
    /// Realtime: how every controller instance waits for the state (`--wait`); `None`: its
    /// own default.
    pub controller_wait: Option<asv_node::controller::StateWait>,
}

/// A controller's `--wait` value.
pub fn wait_name(wait: asv_node::controller::StateWait) -> &'static str {
    use asv_node::controller::StateWait;
    match wait {
        StateWait::Block => "block",
        StateWait::Poll => "poll",
        StateWait::Hybrid => "hybrid",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refusal(text: &str) -> String {
        CpuPins::parse(text, &[0, 1, 3])
            .expect_err("refused")
            .to_string()
    }

    #[test]
    fn cpu_pins_parse_every_role_and_refuse_with_the_reason() {
        let p = CpuPins::parse("plant=0, controller=1,reference=3,supervisor=0", &[0, 1, 3])
            .expect("valid");
        assert_eq!(
            p.roles,
            PerProcess {
                plant: Some(0),
                controller: Some(1),
                reference: Some(3),
                supervisor: Some(0),
            }
        );
        assert_eq!(
            refusal("plant"),
            "`plant`: expected ROLE=CPU, e.g. plant=0,controller=1"
        );
        assert_eq!(
            refusal("plant=x"),
            "`plant=x`: expected ROLE=CPU, e.g. plant=0,controller=1"
        );
        assert_eq!(
            refusal(""),
            "``: expected ROLE=CPU, e.g. plant=0,controller=1"
        );
        assert_eq!(
            refusal("plant=0,vessel=1"),
            "unknown role `vessel` (plant, controller, reference or supervisor)"
        );
        assert_eq!(refusal("plant=0,plant=1"), "plant is given twice");
        assert_eq!(
            refusal("controller=2"),
            "CPU 2 is not one this process may run on (allowed: 0,1,3)"
        );
    }

    #[test]
    fn unpinned_processes_get_every_cpu_back_only_when_the_supervisor_is_pinned() {
        let p = CpuPins::parse("plant=1", &[0, 1, 3]).expect("valid");
        assert_eq!(p.args_for(Role::Plant), ["--cpu", "1"]);
        assert!(p.args_for(Role::Controller).is_empty());
        let p = CpuPins::parse("supervisor=0,controller=3", &[0, 1, 3]).expect("valid");
        assert_eq!(p.args_for(Role::Controller), ["--cpu", "3"]);
        assert_eq!(p.args_for(Role::Reference), ["--cpu", "0,1,3"]);
        assert!(CpuPins::default().args_for(Role::Plant).is_empty());
    }
}
