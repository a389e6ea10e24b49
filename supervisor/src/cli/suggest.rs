//! A tip for a mistyped subcommand that clap's own finds no match for: clap compares names by
//! Jaro similarity, which misses a swap of two letters (`asv rnu` got no tip), so the tip
//! falls back to the optimal string alignment distance (`strsim`, which clap uses too).

use clap::error::{ContextKind, ContextValue, ErrorKind};

/// `e` with a suggested subcommand of `cmd` when it is an unknown subcommand, clap suggested
/// none, and one name is within two edits (swapped neighbours counting one).
pub fn with_suggestion(mut e: clap::Error, cmd: &clap::Command) -> clap::Error {
    if e.kind() != ErrorKind::InvalidSubcommand || e.get(ContextKind::SuggestedSubcommand).is_some()
    {
        return e;
    }
    let Some(ContextValue::String(given)) = e.get(ContextKind::InvalidSubcommand) else {
        return e;
    };
    let best = cmd
        .get_subcommands()
        .map(|s| s.get_name())
        .map(|name| (strsim::osa_distance(given, name), name))
        .filter(|(d, name)| *d <= 2 && *d < name.len())
        .min();
    if let Some((_, name)) = best {
        e.insert(
            ContextKind::SuggestedSubcommand,
            ContextValue::String(name.to_string()),
        );
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tip(args: &[&str]) -> Option<String> {
        let cmd = clap::Command::new("asv")
            .subcommand(clap::Command::new("run"))
            .subcommand(clap::Command::new("swap"));
        let e = cmd.clone().try_get_matches_from(args).expect_err("unknown");
        match with_suggestion(e, &cmd).get(ContextKind::SuggestedSubcommand) {
            Some(ContextValue::String(s)) => Some(s.clone()),
            Some(ContextValue::Strings(s)) => s.first().cloned(),
            _ => None,
        }
    }

    #[test]
    fn a_swap_of_neighbours_gets_a_tip_and_a_stranger_none() {
        assert_eq!(tip(&["asv", "rnu"]).as_deref(), Some("run"));
        assert_eq!(tip(&["asv", "sawp"]).as_deref(), Some("swap"));
        assert_eq!(tip(&["asv", "x"]), None);
    }
}
