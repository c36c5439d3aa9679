//! Reading a store without ever writing to it: open a copy.
//!
//! sled has no read-only mode, and its recovery on open rewrites the database file: past
//! a damaged byte it discards (zeroes) the rest, which would destroy what salvage could
//! still read. So commands that only read and must work on a damaged store (`verify`,
//! `export`) open a copy, made while holding sled's own lock (so no writer is mid-way).

use std::fs::File;
use std::path::Path;

use crate::error::StoreError;
use crate::log::Store;

fn io(context: String) -> impl FnOnce(std::io::Error) -> StoreError {
    move |source| StoreError::Io { context, source }
}

fn copy_tree(from: &Path, to: &Path) -> Result<(), StoreError> {
    std::fs::create_dir_all(to).map_err(io(format!("creating {}", to.display())))?;
    let entries = std::fs::read_dir(from).map_err(io(format!("listing {}", from.display())))?;
    for entry in entries {
        let entry = entry.map_err(io(format!("listing {}", from.display())))?;
        let target = to.join(entry.file_name());
        let kind = entry
            .file_type()
            .map_err(io(format!("reading {}", entry.path().display())))?;
        if kind.is_dir() {
            copy_tree(&entry.path(), &target)?;
        } else if kind.is_file() {
            std::fs::copy(entry.path(), &target)
                .map_err(io(format!("copying {}", entry.path().display())))?;
        }
    }
    Ok(())
}

/// Opens, for reading, a copy of the store of `data_dir` made in the empty folder
/// `scratch` (which the caller removes afterwards). The store's own files are only read.
/// Fails with [`StoreError::Locked`] while another process has the store open.
pub fn open_copy(data_dir: &Path, scratch: &Path) -> Result<Store, StoreError> {
    let db_dir = data_dir.join("store");
    if db_dir.join("db").exists() {
        let db = File::open(db_dir.join("db"))
            .map_err(io(format!("opening {}", db_dir.join("db").display())))?;
        // The lock sled takes (flock on its file): no writer is mid-way while we copy.
        use std::os::unix::io::AsRawFd;
        // SAFETY: flock on a file descriptor we own; released when `db` is closed.
        if unsafe { libc::flock(db.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            return Err(StoreError::Locked { path: db_dir });
        }
        copy_tree(&db_dir, &scratch.join("store"))?;
        let acked = data_dir.join("acked");
        if acked.exists() {
            std::fs::copy(&acked, scratch.join("acked"))
                .map_err(io(format!("copying {}", acked.display())))?;
        }
        drop(db);
    }
    Store::builder(scratch).catch_up(false).open()
}
