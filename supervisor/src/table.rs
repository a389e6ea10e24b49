//! Text tables for the terminal: every column as wide as its widest cell, two spaces between
//! columns, so a large value never runs into its neighbour (fixed widths printed
//! `432013.31330642.9` for an ITAE beside an effort). Widths count characters, not bytes
//! (`ψ`, `τ`, `µ`). [`timing_table`] is `timing.json` in words.

use asv_run_folder::timing_json::{LatencyStats, Timing};

/// How a column's cells line up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Align {
    /// Text: flush left.
    Left,
    /// Numbers: flush right.
    Right,
}

/// A table built row by row and rendered once every width is known.
#[derive(Debug, Clone)]
pub struct Table {
    align: Vec<Align>,
    rows: Vec<Vec<String>>,
}

/// Space between two columns.
const GAP: usize = 2;

impl Table {
    /// A table whose columns line up as `align` says; `header` is its first row.
    pub fn new(align: &[Align], header: &[&str]) -> Self {
        let mut t = Self {
            align: align.to_vec(),
            rows: Vec::new(),
        };
        t.row(header.iter().map(|h| h.to_string()).collect());
        t
    }

    /// Appends a row; missing trailing cells are empty, extra ones are dropped.
    pub fn row(&mut self, mut cells: Vec<String>) {
        cells.resize(self.align.len(), String::new());
        self.rows.push(cells);
    }

    /// The rows, each ending in a newline and without trailing spaces.
    pub fn render(&self) -> String {
        let width = |c: usize| {
            self.rows
                .iter()
                .map(|r| r[c].chars().count())
                .max()
                .unwrap_or(0)
        };
        let widths: Vec<usize> = (0..self.align.len()).map(width).collect();
        let mut out = String::new();
        for r in &self.rows {
            let mut line = String::new();
            for (c, cell) in r.iter().enumerate() {
                if c > 0 {
                    line.push_str(&" ".repeat(GAP));
                }
                let pad = " ".repeat(widths[c] - cell.chars().count());
                match self.align[c] {
                    Align::Left => {
                        line.push_str(cell);
                        line.push_str(&pad);
                    }
                    Align::Right => {
                        line.push_str(&pad);
                        line.push_str(cell);
                    }
                }
            }
            out.push_str(line.trim_end());
            out.push('\n');
        }
        out
    }
}

/// A short human summary of the timing.
pub fn timing_table(t: &Timing) -> String {
    let mut latencies = Table::new(
        &[[Align::Left].as_slice(), &[Align::Right; 6]].concat(),
        &[
            "latency [µs]",
            "samples",
            "p50",
            "p90",
            "p99",
            "p99.9",
            "max",
        ],
    );
    let mut row = |name: &str, l: &LatencyStats| {
        latencies.row(vec![
            name.to_string(),
            l.samples.to_string(),
            format!("{:.1}", l.p50),
            format!("{:.1}", l.p90),
            format!("{:.1}", l.p99),
            format!("{:.1}", l.p999),
            format!("{:.1}", l.max),
        ])
    };
    let mut s = format!(
        "{} run: {} ticks in {:.2} s ({:.0} ticks/s), deadline misses {}, skipped ticks {}, lost samples {}, rejected commands {}\n",
        t.mode, t.ticks, t.wall_time_s, t.ticks_per_second, t.deadline_misses, t.skipped_ticks, t.lost_samples, t.rejected_commands
    );
    if t.wake_lateness_us.samples > 0 {
        row("wake-up lateness", &t.wake_lateness_us);
    }
    row("loop (state→cmd)", &t.loop_latency_us);
    row("  state→controller", &t.breakdown_us.state_to_controller);
    row("  controller compute", &t.breakdown_us.controller_compute);
    row("  command→plant", &t.breakdown_us.command_to_plant);
    s.push_str(&latencies.render());
    let m = &t.memory_kib;
    s.push_str(&format!(
        "peak RSS [KiB]: plant {}, controller {}, reference {}, supervisor {}\n",
        m.plant, m.controller, m.reference, m.supervisor
    ));
    let c = &t.cpu_percent;
    s.push_str(&format!(
        "CPU [% of a core]: plant {:.1}, controller {:.1}, reference {:.1}, supervisor {:.1}\n",
        c.plant, c.controller, c.reference, c.supervisor
    ));
    let h = &t.host;
    let c = &h.involuntary_context_switches;
    s.push_str(&format!(
        "host: steal {:.1} % of CPU time; involuntary context switches: plant {}, controller {}, reference {}, supervisor {}\n",
        h.steal_percent, c.plant, c.controller, c.reference, c.supervisor
    ));
    let u = &t.startup_ms;
    s.push_str(&format!(
        "start-up [ms]: spawn {:.1}, node creation {:.1}, connection {:.1}, handshake {:.1}, total {:.1}\n",
        u.spawn, u.node_creation, u.connection, u.handshake, u.total
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_fit_their_widest_cell_and_never_touch() {
        let mut t = Table::new(
            &[Align::Left, Align::Right, Align::Right],
            &["axis", "ITAE", "τ"],
        );
        t.row(vec![
            "ψ [rad]".into(),
            "432013.31".into(),
            "330642.9".into(),
        ]);
        t.row(vec!["x".into(), "1.5".into(), String::new()]);
        let text = t.render();
        assert_eq!(
            text,
            "axis          ITAE         τ\n\
             ψ [rad]  432013.31  330642.9\n\
             x              1.5\n"
        );
    }
}
