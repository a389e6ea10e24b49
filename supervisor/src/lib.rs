//! The ASV loop's supervisor library: the live run, the in-process simulation, the metrics and
//! the offline tools. The run folder's formats are `asv_run_folder`'s; the scenario, the tick
//! and the wire are the node runtime's (`asv_node`). The binaries in `src/bin` and `src/main.rs` are thin layers over it.

pub mod describe;
pub mod host;
pub mod live;
pub mod metrics;
pub mod offline;
pub mod output;
pub mod shipped;
pub mod sim;
pub mod table;
pub mod writeback;

#[cfg(test)]
mod trees {
    //! The live supervisor and the offline tools stay apart: `live/` never names
    //! `crate::offline`, and of the offline tools only `bench` (which starts live runs)
    //! names `crate::live`.

    use std::path::{Path, PathBuf};

    fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).expect("a source folder").flatten() {
            let p = e.path();
            if p.is_dir() {
                sources(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }

    fn naming(tree: &str, path: &str) -> Vec<String> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src").join(tree);
        let mut files = Vec::new();
        sources(&root, &mut files);
        assert!(files.len() > 5, "{}: {files:?}", root.display());
        files
            .into_iter()
            .filter(|f| {
                // Code, not the doc comments that point at the other tree.
                std::fs::read_to_string(f)
                    .expect("a source file")
                    .lines()
                    .any(|l| !l.trim_start().starts_with("//") && l.contains(path))
            })
            .map(|f| f.strip_prefix(&root).expect("inside").display().to_string())
            .collect()
    }

    #[test]
    fn the_live_supervisor_and_the_offline_tools_do_not_import_each_other() {
        assert_eq!(naming("live", "crate::offline"), Vec::<String>::new());
        let offline: Vec<String> = naming("offline", "crate::live")
            .into_iter()
            .filter(|f| !f.starts_with("bench/"))
            .collect();
        assert_eq!(offline, Vec::<String>::new());
    }
}
