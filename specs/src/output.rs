//! Where a run's files go. A run writes into a fresh folder beside its
//! target and moves it into place only when it is done, so a folder never
//! holds a mix of two runs (a stale `failures/`, half-written files), and an
//! unwritable target is found before the simulation starts. A run that ends
//! in an error leaves the target as it was.
//!
//! Nothing of the user's is ever replaced: a run replaces only a missing
//! target, an empty folder or a folder an earlier run wrote (it holds the
//! marker file [`MARKER`]); anything else (a file, a link, a device, a
//! folder of other files) is refused before the simulation starts. Two runs
//! into one target at once are refused too: a run holds a lock file beside
//! its target (`.NAME.lock`, removed when it ends) for as long as it runs.
//!
//! The default target is `out/<spec name>` for a plain run; a run with
//! `--set` or `--solver` goes to `out/<spec name>@<8 hex digits>`, a hash
//! of its overrides, so it never overwrites the plain run's outputs (its
//! `summary.json` lists the overrides).

use crate::load::SpecError;
use crate::motion::MotionError;
use std::fs::{File, OpenOptions, TryLockError};
use std::path::{Path, PathBuf};

/// The file in every run folder that says a run wrote it, so that a later
/// run may replace the folder.
pub const MARKER: &str = ".qpstack-run";

/// The default output folder of a run of spec `name` with `overrides`.
pub fn default_folder(name: &str, overrides: &[String]) -> PathBuf {
    let base = PathBuf::from("out");
    if overrides.is_empty() {
        return base.join(name);
    }
    // FNV-1a over the overrides: stable from one build to the next.
    let mut hash: u32 = 0x811c_9dc5;
    for byte in overrides.join("\n").bytes() {
        hash ^= u32::from(byte);
        hash = hash.wrapping_mul(0x0100_0193);
    }
    base.join(format!("{name}@{hash:08x}"))
}

/// A run's folder while it is written: `staging` beside `target`, and
/// the lock on `target` held meanwhile.
#[derive(Debug)]
pub struct RunFolder {
    target: PathBuf,
    staging: PathBuf,
    /// Released (and its file removed) after the folder is dropped.
    _lock: Lock,
    done: bool,
}

/// A lock file held open and locked; removed when dropped, while still
/// held: a run that opened it meanwhile finds it gone after locking and
/// locks anew (see [`lock`]).
#[derive(Debug)]
struct Lock {
    _file: File,
    path: PathBuf,
}

impl Drop for Lock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

impl RunFolder {
    /// A fresh staging folder beside `target` (which need not exist yet);
    /// an error says now if the place cannot be written.
    pub fn create(target: &Path) -> Result<Self, RunError> {
        let name = target
            .file_name()
            .ok_or_else(|| output_error(target, "an output folder needs a name"))?;
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).map_err(|e| output_error(&parent, e))?;
        let mut lock_name = std::ffi::OsString::from(".");
        lock_name.push(name);
        lock_name.push(".lock");
        let lock = lock(target, &parent.join(lock_name))?;
        replaceable(target)?;
        let mut staging_name = std::ffi::OsString::from(".");
        staging_name.push(name);
        staging_name.push(format!(".partial-{}", std::process::id()));
        let staging = parent.join(staging_name);
        if staging.exists() {
            std::fs::remove_dir_all(&staging).map_err(|e| output_error(&staging, e))?;
        }
        std::fs::create_dir(&staging).map_err(|e| output_error(&staging, e))?;
        let folder = Self {
            target: target.to_path_buf(),
            staging,
            _lock: lock,
            done: false,
        };
        let marker = "A qpstack run wrote this folder: the next run into it replaces it.\n";
        std::fs::write(folder.staging.join(MARKER), marker)
            .map_err(|e| output_error(&folder.staging, e))?;
        Ok(folder)
    }

    /// Where to write now.
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// Moves the finished folder into place, replacing an older run's. If
    /// something else took the target's place meanwhile, the run's folder
    /// is moved beside it instead (`NAME.PID`), and the error says so.
    pub fn commit(mut self) -> Result<PathBuf, RunError> {
        if let Err(refused) = replaceable(&self.target) {
            let mut beside = self.target.clone().into_os_string();
            beside.push(format!(".{}", std::process::id()));
            let beside = PathBuf::from(beside);
            std::fs::rename(&self.staging, &beside).map_err(|e| output_error(&beside, e))?;
            self.done = true;
            let why = match refused {
                RunError::Output { reason, .. } => reason,
                other => other.to_string(),
            };
            return Err(output_error(
                &self.target,
                format!("{why}; this run's outputs are in {}", beside.display()),
            ));
        }
        if std::fs::symlink_metadata(&self.target).is_ok() {
            let mut old_name = self.staging.clone().into_os_string();
            old_name.push(".old");
            let old = PathBuf::from(old_name);
            std::fs::rename(&self.target, &old).map_err(|e| output_error(&self.target, e))?;
            std::fs::rename(&self.staging, &self.target)
                .map_err(|e| output_error(&self.target, e))?;
            std::fs::remove_dir_all(&old).map_err(|e| output_error(&old, e))?;
        } else {
            std::fs::rename(&self.staging, &self.target)
                .map_err(|e| output_error(&self.target, e))?;
        }
        self.done = true;
        Ok(self.target.clone())
    }
}

impl Drop for RunFolder {
    fn drop(&mut self) {
        if !self.done {
            // A run that failed leaves no partial folder behind; if even
            // that fails there is nothing better to do than leave it.
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

/// Makes `dir` the folder of a command that writes several outputs into it
/// (`compare`): it must be missing, empty or one a qpstack command wrote,
/// as a run's; it is marked as such.
pub fn claim_folder(dir: &Path) -> Result<(), RunError> {
    replaceable(dir)?;
    std::fs::create_dir_all(dir).map_err(|e| output_error(dir, e))?;
    let marker = "A qpstack command wrote this folder: the next one into it may replace it.\n";
    std::fs::write(dir.join(MARKER), marker).map_err(|e| output_error(dir, e))
}

/// Why `target` may not be replaced by a run, if it may not.
fn replaceable(target: &Path) -> Result<(), RunError> {
    let refuse = |what: &str| {
        Err(output_error(
            target,
            format!(
                "it is {what}, not a folder a qpstack run wrote (those hold `{MARKER}`), and a \
                 run replaces nothing else: give another --out, or move it away yourself"
            ),
        ))
    };
    let meta = match std::fs::symlink_metadata(target) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(output_error(target, e)),
        Ok(meta) => meta,
    };
    if meta.file_type().is_symlink() {
        return refuse("a symbolic link");
    }
    if meta.is_file() {
        return refuse("a file");
    }
    if !meta.is_dir() {
        return refuse("a device or other special file");
    }
    let marked = std::fs::symlink_metadata(target.join(MARKER)).is_ok_and(|m| m.is_file());
    let empty = std::fs::read_dir(target)
        .map_err(|e| output_error(target, e))?
        .next()
        .is_none();
    if marked || empty {
        Ok(())
    } else {
        refuse("a folder of other files")
    }
}

/// The lock on `target`: `path` created and locked, or an error if another
/// run holds it.
fn lock(target: &Path, path: &Path) -> Result<Lock, RunError> {
    loop {
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path)
            .map_err(|e| output_error(path, e))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                return Err(output_error(
                    target,
                    format!(
                        "another qpstack run is writing it now (it holds {}): wait for it to \
                         end, or give another --out",
                        path.display()
                    ),
                ))
            }
            Err(TryLockError::Error(e)) => return Err(output_error(path, e)),
        }
        // The run that held it may have removed it before this one locked:
        // then the lock is on a file no one else can find. Lock anew.
        if same_file(&file, path) {
            return Ok(Lock {
                _file: file,
                path: path.to_path_buf(),
            });
        }
    }
}

/// Whether `path` still names the open `file`.
#[cfg(unix)]
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

/// Whether `path` still names the open `file` (a removed file cannot be
/// reopened by name while open here).
#[cfg(not(unix))]
fn same_file(_file: &File, path: &Path) -> bool {
    path.exists()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_target_the_user_took_during_the_run_is_kept_and_the_run_goes_beside_it() {
        let dir = std::env::temp_dir().join(format!("qpstack-output-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let target = dir.join("run");
        let folder = RunFolder::create(&target).unwrap();
        std::fs::write(folder.path().join("summary.json"), "{}").unwrap();
        // Meanwhile the user puts a folder of their own there.
        std::fs::create_dir_all(&target).unwrap();
        std::fs::write(target.join("notes.txt"), "mine").unwrap();
        let err = folder.commit().unwrap_err().to_string();
        let beside = dir.join(format!("run.{}", std::process::id()));
        assert!(
            err.contains("a folder of other files") && err.contains("this run's outputs are in"),
            "{err}"
        );
        assert_eq!(err.matches("cannot write").count(), 1, "{err}");
        assert_eq!(
            std::fs::read_to_string(target.join("notes.txt")).unwrap(),
            "mine"
        );
        assert!(beside.join("summary.json").is_file() && beside.join(MARKER).is_file());
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Why a run could not complete.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The spec is wrong.
    #[error("{0}")]
    Spec(#[from] SpecError),
    /// The backend asked for is not built in.
    #[error("{0}")]
    Backend(#[from] crate::controller::ControllerError),
    /// The motion measures could not take the command in.
    #[error("{0}")]
    Motion(#[from] MotionError),
    /// The measured states to replay could not be read.
    #[error("{0}")]
    States(String),
    /// An output could not be written.
    #[error("cannot write {what}: {reason}")]
    Output {
        /// Which output.
        what: String,
        /// Why.
        reason: String,
    },
}

/// An output that could not be written, and why.
pub(crate) fn output_error(what: &Path, e: impl std::fmt::Display) -> RunError {
    RunError::Output {
        what: what.display().to_string(),
        reason: e.to_string(),
    }
}

/// Writes `text` to `path` through a temporary file in the same folder.
pub fn write_atomically(path: &Path, text: &str) -> Result<(), RunError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(|e| output_error(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| output_error(path, e))
}
