//! `log.csv`, the one definition of its format: one tick of a run as a row, its columns
//! ([`Column`]), the writer that gives every mode the same bytes and the reader ([`LogReader`])
//! that the report, the metrics and the tests read it back with.

mod column;
pub mod histograms;
mod lines;
mod log_writer;
pub mod mcap_log;
mod mcap_scene;
mod number;
mod reader;
mod rows;
mod tick;
pub mod timing_csv;

pub use column::{Column, LOG_HEADER};
pub use histograms::TimingHistograms;
pub use lines::LogReadError;
pub use log_writer::{write_log, write_row, LogFormat, LogWriter};
pub use number::{write_f64, write_u64};
pub use reader::{count_rows, read_rows, LogReader, LogRow};
pub use rows::{RowFormat, RowWriter};
pub use tick::{ControllerLabel, LawName, TickRecord};
pub use timing_csv::{TickTiming, TimingReader, TimingWriter, Verdict};

#[cfg(test)]
mod tests {
    use super::*;
    use asv_controller::ControllerKind;

    #[test]
    fn header_has_27_columns_and_rows_match() {
        assert_eq!(LOG_HEADER.split(',').count(), 27);
        let r = TickRecord::new(
            3,
            0.03,
            [1.0, 2.0, 0.5],
            [0.1, 0.0, -0.25],
            [1.5, 2.0, 0.5],
            [1.0, 0.0, 0.0],
            [1.0; 9],
            ControllerLabel::builtin(ControllerKind::FuzzyPid, 2),
        );
        let mut buf = Vec::new();
        write_row(&mut buf, &r).expect("writing to a Vec cannot fail");
        let line = String::from_utf8(buf).expect("ASCII");
        assert_eq!(line.trim_end().split(',').count(), 27);
        assert!(line.starts_with("3,0.03,1.0,2.0,0.5,0.1,0.0,-0.25,1.5,2.0,0.5,0.5,0.0,0.0,"));
        assert!(line.ends_with(",fuzzy-pid#2\n"));
    }

    #[test]
    fn rows_read_back_bit_for_bit() {
        let rows: Vec<TickRecord> = (0..50u64)
            .map(|k| {
                let f = k as f64;
                TickRecord::new(
                    k,
                    f * 0.01,
                    [f.sin(), -0.0, 1e-300 * f],
                    [f.cos() / 3.0, 0.1 + 0.2, -f.sqrt()],
                    [f / 7.0, f.exp(), 0.3],
                    [f.tan(), -1e17, 5e-324],
                    [f / 9.0; 9],
                    ControllerLabel::builtin(ControllerKind::Pid, 1 + k as u32 / 20),
                )
            })
            .collect();
        let mut buf = Vec::new();
        write_log(&mut buf, &rows).expect("writing to a Vec cannot fail");
        let back: Vec<TickRecord> = read_rows(buf.as_slice())
            .collect::<Result<_, _>>()
            .expect("our own log parses");
        assert_eq!(back.len(), rows.len());
        for (a, b) in rows.iter().zip(&back) {
            let bits = |r: &TickRecord| {
                [r.t]
                    .iter()
                    .chain(&r.eta)
                    .chain(&r.nu)
                    .chain(&r.eta_ref)
                    .chain(&r.error)
                    .chain(&r.tau)
                    .chain(&r.gains)
                    .map(|v| v.to_bits())
                    .collect::<Vec<u64>>()
            };
            assert_eq!(bits(a), bits(b));
            assert_eq!((a.k, a.controller), (b.k, b.controller));
        }
    }

    #[test]
    fn garbled_rows_are_errors_naming_the_line() {
        let text = format!("{LOG_HEADER}\n0,0,1\n");
        let err = read_rows(text.as_bytes())
            .next()
            .expect("one row")
            .expect_err("a short row is refused");
        assert_eq!(err.to_string(), "line 2: expected 27 fields, got 3");
        let err = read_rows("tick,t\n".as_bytes())
            .next()
            .expect("a header")
            .expect_err("a wrong header is refused");
        assert_eq!(
            err.to_string(),
            "line 1: not a log.csv header: 2 columns, expected 27 (no `x` column)"
        );
        let long = format!(
            "{LOG_HEADER}\n{}\n",
            "1".repeat(super::reader::MAX_LOG_LINE + 1)
        );
        let err = read_rows(long.as_bytes())
            .next()
            .expect("a row")
            .expect_err("too long");
        assert_eq!(err.to_string(), "line 2: longer than 4096 bytes");
        let err = read_rows("".as_bytes())
            .next()
            .expect("an error")
            .expect_err("an empty file is refused");
        assert_eq!(
            err.to_string(),
            "line 1: empty file: expected the log.csv header"
        );
    }

    fn sample() -> TickRecord {
        TickRecord::new(
            7,
            0.07,
            [1.0, 2.0, 3.0],
            [4.0, 5.0, 6.0],
            [7.5, 8.5, 9.5],
            [10.0, 11.0, 12.0],
            [13.0, 14.0, 15.0, 16.0, 17.0, 18.0, 19.0, 20.0, 21.0],
            ControllerLabel::builtin(ControllerKind::Pid, 3),
        )
    }

    fn log_text(rows: &[TickRecord]) -> String {
        let mut buf = Vec::new();
        write_log(&mut buf, rows).expect("writing to a Vec cannot fail");
        String::from_utf8(buf).expect("ASCII")
    }

    #[test]
    fn every_column_reads_back_as_written() {
        let r = sample();
        let text = log_text(&[r]);
        let row = LogReader::new(text.as_bytes())
            .next()
            .expect("a row")
            .expect("our own row parses");
        let fields: Vec<&str> = text.lines().nth(1).expect("a row").split(',').collect();
        for c in Column::ALL {
            if c == Column::Controller {
                assert!(row.get(c).is_nan() && r.get(c).is_nan());
                assert_eq!(fields[c.index()], "pid#3");
                continue;
            }
            assert_eq!(row.get(c).to_bits(), r.get(c).to_bits(), "{}", c.name());
            assert_eq!(
                fields[c.index()].parse::<f64>(),
                Ok(r.get(c)),
                "{}",
                c.name()
            );
        }
        assert_eq!(
            row.get3(Column::GAINS[6..].try_into().expect("3")),
            [19.0, 20.0, 21.0]
        );
        assert_eq!(row.to_record(), Ok(r));
    }

    #[test]
    fn a_users_controller_name_reads_back_and_a_malformed_one_is_refused() {
        let text = log_text(&[sample()]).replace("pid#3", "feedback-linearization#1");
        let row = LogReader::new(text.as_bytes())
            .next()
            .expect("a row")
            .expect("any controller name reads");
        assert_eq!(row.controller, "feedback-linearization#1");
        let back = read_rows(text.as_bytes())
            .next()
            .expect("a row")
            .expect("a valid name is a record");
        assert_eq!(back.controller.to_string(), "feedback-linearization#1");
        assert_eq!(back.controller.name(), "feedback-linearization");
        let bad = log_text(&[sample()]).replace("pid#3", "Fancy_Law#1");
        let err = read_rows(bad.as_bytes())
            .next()
            .expect("a row")
            .expect_err("not a controller name");
        assert_eq!(
            err.to_string(),
            "line 2: controller: `Fancy_Law` is not a controller name"
        );
    }

    #[test]
    fn faults_are_named_by_line_and_column() {
        let good = log_text(&[sample(), sample()]);
        let spoil = |col: Column, with: &str| {
            let mut lines: Vec<String> = good.lines().map(String::from).collect();
            let mut f: Vec<String> = lines[2].split(',').map(String::from).collect();
            f[col.index()] = with.to_string();
            lines[2] = f.join(",");
            let text = lines.join("\n");
            let mut reader = LogReader::new(text.as_bytes());
            assert!(reader.next().expect("row 1").is_ok());
            let e = reader.next().expect("row 2").expect_err("spoiled");
            assert!(reader.next().is_none(), "reading stops at the first fault");
            e.to_string()
        };
        assert_eq!(
            spoil(Column::Tick, "-1"),
            "line 3: tick: `-1` is not a tick number"
        );
        assert_eq!(
            spoil(Column::EY, "abc"),
            "line 3: e_y: `abc` is not a number"
        );
        assert_eq!(
            spoil(Column::X, "inf"),
            "line 3: x: `inf` is not a finite number"
        );
        assert_eq!(spoil(Column::Controller, "#2"), "line 3: controller: empty");
        let header = good.replacen("tau_y", "tau_v", 1);
        let e = LogReader::new(header.as_bytes())
            .next()
            .expect("an error")
            .expect_err("a wrong header");
        assert_eq!(
            e.to_string(),
            "line 1: not a log.csv header: column 16 is `tau_v`, expected `tau_y`"
        );
    }
}
