//! A file that is made durable while it grows, so that the `fsync` before its rename waits
//! only for the last chunk.
//!
//! Why: `log.csv` of a 100,000-tick lockstep run is 35 MB, written in under a second. Synced
//! only at the end, its `fsync` took 42 ms here, a twentieth of the whole `asv run` command:
//! on a virtual disk a flush makes the host write everything since the last one, so its cost
//! grows with the bytes and not with the number of flushes (asking the kernel to start
//! writeback early, `sync_file_range`, left 33 ms). Every [`SYNC_CHUNK`] bytes, [`Writeback`]
//! wakes a thread that calls `fdatasync` on the file while the run goes on; the final
//! `sync_all` then took 4–5 ms. The writer never waits for that thread: a request while a
//! sync is under way is folded into the next one.
//!
//! An error of a background sync is kept and returned by [`Writeback::into_file`]: the
//! descriptor is shared, so the kernel reports a write-back error to one sync only.

use std::fs::File;
use std::io::{self, Write};
use std::sync::mpsc::{self, SyncSender, TrySendError};
use std::thread::JoinHandle;

/// Bytes written between two background syncs: a run of 100,000 lockstep ticks asks for
/// about eight, a realtime run one every few minutes.
pub const SYNC_CHUNK: u64 = 4 << 20;

/// A file written front to back, synced in the background every [`SYNC_CHUNK`] bytes.
#[derive(Debug)]
pub struct Writeback {
    file: File,
    /// Bytes written since the last request.
    unsynced: u64,
    /// Requests to the sync thread, and the thread; `None` if it could not be started (then
    /// the final sync does all the work).
    syncer: Option<(SyncSender<()>, JoinHandle<io::Result<u64>>)>,
}

impl Writeback {
    /// Wraps a file opened for writing.
    pub fn new(file: File) -> Self {
        let syncer = file.try_clone().ok().and_then(|clone| {
            let (tx, rx) = mpsc::sync_channel::<()>(1);
            std::thread::Builder::new()
                .name("log-sync".into())
                .spawn(move || {
                    let mut syncs = 0;
                    while rx.recv().is_ok() {
                        clone.sync_data()?;
                        syncs += 1;
                    }
                    Ok(syncs)
                })
                .ok()
                .map(|handle| (tx, handle))
        });
        Self {
            file,
            unsynced: 0,
            syncer,
        }
    }

    /// Waits for the background syncs to end and returns the file, to sync and close, with
    /// the number of background syncs done; the first error of a background sync, if any.
    pub fn into_file(self) -> io::Result<(File, u64)> {
        let Self { file, syncer, .. } = self;
        let syncs = match syncer {
            Some((tx, handle)) => {
                drop(tx);
                handle
                    .join()
                    .map_err(|_| io::Error::other("the log's sync thread panicked"))??
            }
            None => 0,
        };
        Ok((file, syncs))
    }
}

impl Write for Writeback {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.file.write(buf)?;
        self.unsynced += n as u64;
        if self.unsynced >= SYNC_CHUNK {
            if let Some((tx, _)) = &self.syncer {
                match tx.try_send(()) {
                    // Full: a request is pending, and its sync will cover these bytes too.
                    Ok(()) | Err(TrySendError::Full(())) => {}
                    // The thread ended on an error, which `into_file` returns.
                    Err(TrySendError::Disconnected(())) => {}
                }
            }
            self.unsynced = 0;
        }
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    #[test]
    fn the_bytes_are_those_written_and_full_chunks_are_synced_in_the_background() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("f");
        let mut w = Writeback::new(File::create(&path).expect("create"));
        let block: Vec<u8> = (0..=255u8).cycle().take(1 << 20).collect();
        for _ in 0..9 {
            w.write_all(&block).expect("write");
        }
        w.write_all(b"tail").expect("write");
        let (file, syncs) = w.into_file().expect("background syncs");
        // Two whole chunks in 9 MiB: one or two syncs (a request during a sync is folded).
        assert!((1..=2).contains(&syncs), "{syncs} background syncs");
        file.sync_all().expect("sync");
        let mut back = Vec::new();
        File::open(&path)
            .expect("open")
            .read_to_end(&mut back)
            .expect("read");
        assert_eq!(back.len(), (9 << 20) + 4);
        assert!(back[..9 << 20]
            .chunks(1 << 20)
            .all(|c| c == block.as_slice()));
        assert_eq!(&back[9 << 20..], b"tail");
    }

    #[test]
    fn a_small_file_is_left_to_the_final_sync() {
        let dir = tempfile::tempdir().expect("temp dir");
        let mut w = Writeback::new(File::create(dir.path().join("f")).expect("create"));
        w.write_all(b"tick,t\n").expect("write");
        let (_, syncs) = w.into_file().expect("no background error");
        assert_eq!(syncs, 0);
    }
}
