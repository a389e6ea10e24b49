//! `timing.csv`, the one definition of its format: one row per recorded tick with the
//! latencies `timing.json`'s histograms are built from, in integer ns (lossless), the plant's
//! verdict and the epoch applied. The writer streams (bounded memory), the reader checks every
//! line and names the faulty one; the report and the tests read it back with [`TimingReader`].

use std::io::{self, BufRead, Write};

use super::lines::LogReadError;
use super::number::write_u64;
use super::rows::{RowFormat, RowWriter};

/// `timing.csv`'s header.
pub const TIMING_HEADER: &str = "tick,wake_lateness_ns,state_to_controller_ns,compute_ns,\
                                 command_to_plant_ns,state_to_cmd_ns,verdict,epoch";

/// Fields in a row.
const FIELDS: usize = 8;

/// Longest line the reader accepts, bytes (a row of ours is at most about 150): a file that
/// is not ours is refused, never read whole into memory.
const MAX_LINE: usize = 512;

/// What the plant did with a tick: the plant's own [`Verdict`], recorded in the `verdict`
/// column in the words of [`verdict_word`].
pub use asv_plant::Verdict;

/// The verdicts in the words `timing.csv` writes them, one per way the plant can treat a
/// tick (the counts of `timing.json` say the same: `deadline_misses`, `rejected_commands`,
/// `skipped_ticks`).
const VERDICTS: [(Verdict, &str); 4] = [
    (Verdict::Applied, "applied"),
    (Verdict::DeadlineMiss, "deadline-miss"),
    (Verdict::Rejected, "rejected"),
    (Verdict::Skipped, "skipped"),
];

/// The word for `v` in `timing.csv`.
pub fn verdict_word(v: Verdict) -> &'static str {
    VERDICTS
        .iter()
        .find(|(w, _)| *w == v)
        .map(|(_, s)| *s)
        .expect("every verdict has a word")
}

/// The verdict called `word` in `timing.csv`.
pub fn verdict_from_word(word: &str) -> Option<Verdict> {
    VERDICTS.iter().find(|(_, s)| *s == word).map(|(v, _)| *v)
}

/// The timing of tick `k` as the recorder measured it; `None` where a value does not exist.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickTiming {
    /// Tick `k`.
    pub tick: u64,
    /// The plant woke for tick `k` after `t₀ + k·dt` (realtime only).
    pub wake_lateness_ns: Option<u64>,
    /// Plant publishes `state_k` → controller holds `state_k` and `ref_k` (with the command).
    pub state_to_controller_ns: Option<u64>,
    /// Controller holds its inputs → publishes `cmd_k`.
    pub compute_ns: Option<u64>,
    /// Controller publishes `cmd_k` → plant holds it.
    pub command_to_plant_ns: Option<u64>,
    /// Plant publishes `state_k` → plant holds `cmd_k` (ticks whose command was applied).
    pub state_to_cmd_ns: Option<u64>,
    /// What the plant did with the tick.
    pub verdict: Verdict,
    /// The epoch whose command was applied (or held under a failsafe).
    pub epoch: u32,
}

/// `timing.csv`'s format.
#[derive(Debug)]
pub struct TimingFormat;

impl RowFormat for TimingFormat {
    type Row = TickTiming;
    const HEADER: &'static str = TIMING_HEADER;
    fn write(out: &mut impl Write, t: &TickTiming) -> io::Result<()> {
        write_u64(out, t.tick)?;
        for v in [
            t.wake_lateness_ns,
            t.state_to_controller_ns,
            t.compute_ns,
            t.command_to_plant_ns,
            t.state_to_cmd_ns,
        ] {
            match v {
                Some(v) => {
                    out.write_all(b",")?;
                    write_u64(out, v)?;
                }
                None => out.write_all(b",")?,
            }
        }
        writeln!(out, ",{},{}", verdict_word(t.verdict), t.epoch)
    }
}

/// `timing.csv` as it streams.
pub type TimingWriter<W> = RowWriter<W, TimingFormat>;

/// The rows of `timing.csv`, checked against the header first and each against the one
/// before (ticks increase); stops at the first error, which names its line.
#[derive(Debug)]
pub struct TimingReader<R> {
    input: R,
    buf: Vec<u8>,
    /// Lines read so far, i.e. the number of the last one.
    line: u64,
    last_tick: Option<u64>,
    done: bool,
}

impl<R: BufRead> TimingReader<R> {
    /// Reads `input`; the header is checked on the first call of `next`.
    pub fn new(input: R) -> Self {
        Self {
            input,
            buf: Vec::with_capacity(MAX_LINE + 1),
            line: 0,
            last_tick: None,
            done: false,
        }
    }

    /// The next line without its newline; `Ok(None)` at the end of the file.
    fn next_line(&mut self) -> Result<Option<&str>, LogReadError> {
        super::lines::read_line(&mut self.input, &mut self.buf, MAX_LINE, &mut self.line)
    }

    fn fault(&self, reason: String) -> LogReadError {
        LogReadError::Line {
            line: self.line.max(1),
            reason,
        }
    }

    fn read_row(&mut self) -> Result<Option<TickTiming>, LogReadError> {
        if self.line == 0 {
            match self.next_line()? {
                None => return Err(self.fault("empty file: expected the timing.csv header".into())),
                Some(h) if h == TIMING_HEADER => {}
                Some(h) => {
                    let why = format!("not a timing.csv header: `{h}`, expected `{TIMING_HEADER}`");
                    return Err(self.fault(why));
                }
            }
        }
        let Some(line) = self.next_line()? else {
            return Ok(None);
        };
        let row = parse_row(line).map_err(|r| self.fault(r))?;
        if let Some(last) = self.last_tick.filter(|l| row.tick <= *l) {
            return Err(self.fault(format!(
                "tick: {} after {last}: ticks must increase",
                row.tick
            )));
        }
        self.last_tick = Some(row.tick);
        Ok(Some(row))
    }
}

impl<R: BufRead> Iterator for TimingReader<R> {
    type Item = Result<TickTiming, LogReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let r = self.read_row().transpose();
        self.done = !matches!(r, Some(Ok(_)));
        r
    }
}

/// Parses one row as [`TimingWriter`] writes it.
fn parse_row(line: &str) -> Result<TickTiming, String> {
    let f: Vec<&str> = line.split(',').collect();
    if f.len() != FIELDS {
        return Err(format!("expected {FIELDS} fields, got {}", f.len()));
    }
    let names: Vec<&str> = TIMING_HEADER.split(',').collect();
    let whole = |i: usize| -> Result<u64, String> {
        f[i].parse()
            .map_err(|_| format!("{}: `{}` is not a whole number", names[i], f[i]))
    };
    let ns = |i: usize| match f[i] {
        "" => Ok(None),
        _ => whole(i).map(Some),
    };
    let verdict = verdict_from_word(f[6]).ok_or_else(|| {
        let words: Vec<String> = VERDICTS.iter().map(|(_, w)| format!("`{w}`")).collect();
        format!(
            "verdict: `{}` is not a verdict; expected one of {}",
            f[6],
            words.join(", ")
        )
    })?;
    let epoch = f[7]
        .parse()
        .map_err(|_| format!("epoch: `{}` is not an epoch", f[7]))?;
    Ok(TickTiming {
        tick: whole(0)?,
        wake_lateness_ns: ns(1)?,
        state_to_controller_ns: ns(2)?,
        compute_ns: ns(3)?,
        command_to_plant_ns: ns(4)?,
        state_to_cmd_ns: ns(5)?,
        verdict,
        epoch,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(tick: u64) -> TickTiming {
        TickTiming {
            tick,
            wake_lateness_ns: Some(1_234),
            state_to_controller_ns: Some(u64::MAX),
            compute_ns: Some(0),
            command_to_plant_ns: Some(7),
            state_to_cmd_ns: Some(44_900),
            verdict: Verdict::Applied,
            epoch: 2,
        }
    }

    fn text(rows: &[TickTiming]) -> String {
        let mut w = TimingWriter::new(Vec::new()).expect("a Vec accepts");
        for r in rows {
            w.row(r).expect("a Vec accepts");
        }
        assert_eq!(w.rows(), rows.len() as u64);
        String::from_utf8(w.finish().expect("a Vec flushes")).expect("ASCII")
    }

    fn read(text: &str) -> Result<Vec<TickTiming>, String> {
        TimingReader::new(text.as_bytes())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| e.to_string())
    }

    #[test]
    fn rows_are_written_as_documented_and_read_back_exactly() {
        let lockstep_miss = TickTiming {
            wake_lateness_ns: None,
            state_to_controller_ns: None,
            compute_ns: None,
            command_to_plant_ns: None,
            state_to_cmd_ns: None,
            verdict: Verdict::DeadlineMiss,
            ..sample(1)
        };
        let skipped = TickTiming {
            verdict: Verdict::Skipped,
            ..lockstep_miss
        };
        let rejected = TickTiming {
            verdict: Verdict::Rejected,
            ..lockstep_miss
        };
        let rows = [
            sample(0),
            lockstep_miss,
            TickTiming { tick: 2, ..skipped },
            TickTiming {
                tick: 9,
                ..rejected
            },
        ];
        let t = text(&rows);
        assert_eq!(
            t,
            format!(
                "{TIMING_HEADER}\n0,1234,18446744073709551615,0,7,44900,applied,2\n\
                 1,,,,,,deadline-miss,2\n2,,,,,,skipped,2\n9,,,,,,rejected,2\n"
            )
        );
        assert_eq!(read(&t), Ok(rows.to_vec()));
    }

    #[test]
    fn every_verdict_has_a_word_that_reads_back() {
        for (v, _) in VERDICTS {
            assert_eq!(verdict_from_word(verdict_word(v)), Some(v));
        }
        assert_eq!(verdict_from_word("late"), None);
    }

    #[test]
    fn faults_are_named_by_line_and_reason() {
        let good = text(&[sample(0), sample(1)]);
        let spoil = |i: usize, with: &str| {
            let mut lines: Vec<String> = good.lines().map(String::from).collect();
            let mut f: Vec<String> = lines[2].split(',').map(String::from).collect();
            f[i] = with.to_string();
            lines[2] = f.join(",");
            read(&lines.join("\n")).expect_err("spoiled")
        };
        assert_eq!(spoil(0, "-1"), "line 3: tick: `-1` is not a whole number");
        assert_eq!(
            spoil(0, "0"),
            "line 3: tick: 0 after 0: ticks must increase"
        );
        assert_eq!(
            spoil(5, "4.5"),
            "line 3: state_to_cmd_ns: `4.5` is not a whole number"
        );
        assert_eq!(
            spoil(6, "late"),
            "line 3: verdict: `late` is not a verdict; expected one of `applied`, \
             `deadline-miss`, `rejected`, `skipped`"
        );
        assert_eq!(spoil(7, "x"), "line 3: epoch: `x` is not an epoch");
        assert_eq!(
            read(&format!("{TIMING_HEADER}\n1,2\n")),
            Err("line 2: expected 8 fields, got 2".into())
        );
        assert_eq!(
            read(""),
            Err("line 1: empty file: expected the timing.csv header".into())
        );
        assert_eq!(
            read("tick,t\n0,0\n"),
            Err(format!(
                "line 1: not a timing.csv header: `tick,t`, expected `{TIMING_HEADER}`"
            ))
        );
        let long = format!("{TIMING_HEADER}\n{}", "1".repeat(10_000_000));
        assert_eq!(
            read(&long),
            Err(format!("line 2: longer than {MAX_LINE} bytes"))
        );
        let mut bytes = format!("{TIMING_HEADER}\n").into_bytes();
        bytes.extend_from_slice(b"\xff,\n");
        let e = TimingReader::new(bytes.as_slice())
            .next()
            .expect("an error")
            .expect_err("not UTF-8");
        assert_eq!(e.to_string(), "line 2: not UTF-8 text");
    }

    #[test]
    fn reading_stops_at_the_first_fault() {
        let t = format!("{TIMING_HEADER}\n0,,,,,,applied,1\nbad\n1,,,,,,applied,1\n");
        let mut r = TimingReader::new(t.as_bytes());
        assert!(r.next().expect("row 1").is_ok());
        assert!(r.next().expect("row 2").is_err());
        assert!(r.next().is_none());
    }
}
