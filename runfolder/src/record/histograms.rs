//! The run's latency histograms, built from the rows of `timing.csv` by one function, and
//! saved as `histograms/<name>.hdr` in HdrHistogram's own V2 serialised form, so that runs can
//! be merged (`Deserializer` + `Histogram::add`) by any HdrHistogram implementation.

use hdrhistogram::serialization::{Deserializer, Serializer, V2Serializer};
use hdrhistogram::Histogram;

use super::timing_csv::TickTiming;

/// The folder of a run the `.hdr` files are written to.
pub const HISTOGRAMS_DIR: &str = "histograms";

/// Suffix of a histogram's file.
pub const HDR_SUFFIX: &str = ".hdr";

/// Significant decimal digits the histograms keep (`timing.json`'s percentiles have them).
const SIGNIFICANT_DIGITS: u8 = 3;

/// One histogram per latency of `timing.csv`, in ns.
#[derive(Debug, Clone, PartialEq)]
pub struct TimingHistograms {
    /// `wake_lateness_ns`.
    pub wake_lateness: Histogram<u64>,
    /// `state_to_cmd_ns`.
    pub state_to_cmd: Histogram<u64>,
    /// `state_to_controller_ns`.
    pub state_to_controller: Histogram<u64>,
    /// `compute_ns`.
    pub compute: Histogram<u64>,
    /// `command_to_plant_ns`.
    pub command_to_plant: Histogram<u64>,
}

impl Default for TimingHistograms {
    fn default() -> Self {
        let h =
            || Histogram::<u64>::new(SIGNIFICANT_DIGITS).expect("3 significant digits is valid");
        Self {
            wake_lateness: h(),
            state_to_cmd: h(),
            state_to_controller: h(),
            compute: h(),
            command_to_plant: h(),
        }
    }
}

impl TimingHistograms {
    /// Adds every value of row `t` that exists: exactly what `timing.csv` holds.
    pub fn record(&mut self, t: &TickTiming) {
        let pairs = [
            (&mut self.wake_lateness, t.wake_lateness_ns),
            (&mut self.state_to_cmd, t.state_to_cmd_ns),
            (&mut self.state_to_controller, t.state_to_controller_ns),
            (&mut self.compute, t.compute_ns),
            (&mut self.command_to_plant, t.command_to_plant_ns),
        ];
        for (h, v) in pairs {
            if let Some(v) = v {
                // Auto-resizing: a value is refused only beyond u64's range, which it is not.
                let _ = h.record(v);
            }
        }
    }

    /// Each histogram with the stem of its file (`state_to_cmd` → `state_to_cmd.hdr`).
    pub fn named(&self) -> [(&'static str, &Histogram<u64>); 5] {
        [
            ("wake_lateness", &self.wake_lateness),
            ("state_to_cmd", &self.state_to_cmd),
            ("state_to_controller", &self.state_to_controller),
            ("compute", &self.compute),
            ("command_to_plant", &self.command_to_plant),
        ]
    }
}

/// `h` in the V2 serialised form (uncompressed: a few KiB, and byte-for-byte what every
/// HdrHistogram reader takes without a deflate step).
pub fn to_hdr(h: &Histogram<u64>) -> Vec<u8> {
    let mut out = Vec::new();
    V2Serializer::new()
        .serialize(h, &mut out)
        .expect("writing a histogram of u64 counts to a Vec cannot fail");
    out
}

/// A histogram read back from its serialised form (V2, or V2 with deflate).
pub fn from_hdr(mut bytes: &[u8]) -> Result<Histogram<u64>, String> {
    Deserializer::new()
        .deserialize(&mut bytes)
        .map_err(|e| format!("not an HdrHistogram V2 histogram: {e:?}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::timing_csv::Verdict;

    #[test]
    fn rows_fill_the_histograms_of_their_values_only_and_round_trip() {
        let mut h = TimingHistograms::default();
        for k in 0..100u64 {
            h.record(&TickTiming {
                tick: k,
                wake_lateness_ns: None,
                state_to_controller_ns: Some(k),
                compute_ns: Some(2 * k),
                command_to_plant_ns: Some(3 * k),
                state_to_cmd_ns: (k % 2 == 0).then_some(1_000_000 + k),
                verdict: Verdict::Applied,
                epoch: 1,
            });
        }
        assert_eq!(h.wake_lateness.len(), 0);
        assert_eq!(h.state_to_cmd.len(), 50);
        assert_eq!(h.compute.max(), 198);
        for (name, hist) in h.named() {
            let back = from_hdr(&to_hdr(hist)).expect("our own file reads");
            assert_eq!(&back, hist, "{name}");
        }
        let mut merged = from_hdr(&to_hdr(&h.compute)).expect("reads");
        merged.add(&h.compute).expect("same range");
        assert_eq!(merged.len(), 200);
        let e = from_hdr(b"not a histogram").expect_err("refused");
        assert!(e.starts_with("not an HdrHistogram V2 histogram"), "{e}");
    }

    /// The snippet of docs/file-formats.md ("Merging runs"), as written there.
    fn merged(runs: &[&str]) -> Result<Histogram<u64>, Box<dyn std::error::Error>> {
        let mut total = Histogram::<u64>::new(3)?;
        for dir in runs {
            let bytes = std::fs::read(format!("{dir}/histograms/state_to_cmd.hdr"))?;
            let h: Histogram<u64> = Deserializer::new().deserialize(&mut bytes.as_slice())?;
            total.add(&h)?;
        }
        Ok(total)
    }

    #[test]
    fn the_documented_merge_adds_the_runs_files() {
        let tmp = tempfile::tempdir().expect("temp dir");
        let mut dirs = Vec::new();
        for (i, values) in [[10_000u64, 20_000], [30_000, 9_000_000]]
            .iter()
            .enumerate()
        {
            let mut h = Histogram::<u64>::new(3).expect("valid");
            values.iter().for_each(|v| h.record(*v).expect("in range"));
            let dir = tmp.path().join(format!("run{i}"));
            std::fs::create_dir_all(dir.join(HISTOGRAMS_DIR)).expect("folder");
            std::fs::write(dir.join("histograms/state_to_cmd.hdr"), to_hdr(&h)).expect("write");
            dirs.push(dir.to_str().expect("utf-8").to_string());
        }
        let names: Vec<&str> = dirs.iter().map(String::as_str).collect();
        let total = merged(&names).expect("both files merge");
        assert_eq!(total.len(), 4);
        assert!(total.equivalent(total.max(), 9_000_000));
        assert!(merged(&["/nonexistent"]).is_err());
    }
}
