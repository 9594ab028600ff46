//! Where the open bag file's bytes go. Each commit (the chunks of a flush
//! and the provisional tail after them) is applied whole or, if a write
//! fails, undone ([`Committer`]).
//!
//! A SIGKILL cuts a write in flight short at a page boundary, which would
//! leave the file without its footer: no reader opens it until `repair`. So
//! a recorder started by the program hands its commits to a helper process,
//! `<program> __bag-io FILE`, which the kill does not reach (its own process
//! group, SIGINT/SIGTERM/SIGHUP ignored). The helper applies every commit it
//! received whole, discards a commit its parent died while sending, and
//! exits when its input closes. It holds an exclusive `flock` on the file
//! for as long as it lives, as an in-process writer does: a reader that
//! needs the last commit of a killed recorder takes a shared lock first, and
//! `repair` refuses a file that is still locked.

use std::ffi::OsStr;
use std::fs::File;
use std::io::{self, Read, Write};
use std::os::unix::fs::FileExt;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, ExitCode, Stdio};

/// The hidden subcommand that runs [`helper_main`].
pub const HELPER_ARG: &str = "__bag-io";

/// When a commit's bytes are synced to disk (`fdatasync`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum SyncMode {
    /// Not at all (`--no-sync`).
    Never,
    /// Before the commit is answered: its answer says it is on disk.
    Before,
    /// Right after it is answered, by the helper, while the writer goes on
    /// (each chunk's sync held the writer up, and through it the
    /// simulation); a failed sync is the answer to the next commit, which
    /// is then not applied. In this process, as `Before`.
    After,
}

impl SyncMode {
    /// The frame's sync byte.
    fn byte(self) -> u8 {
        match self {
            SyncMode::Never => 0,
            SyncMode::Before => 1,
            SyncMode::After => 2,
        }
    }

    /// The mode of a frame's sync byte (an unknown one: no sync).
    fn of_byte(b: u8) -> Self {
        match b {
            1 => SyncMode::Before,
            2 => SyncMode::After,
            _ => SyncMode::Never,
        }
    }
}

/// Applies commits to the file: the tail on disk always starts at `at`, and
/// a commit overwrites it with new data plus a new tail.
pub(crate) struct Committer {
    file: File,
    /// Offset of the tail on disk (the end of the data section).
    at: u64,
    /// The tail on disk, put back if a commit fails half way (a full disk).
    tail: Vec<u8>,
}

impl Committer {
    /// Takes the file's exclusive lock: one writer per file, and readers can wait for it.
    fn new(file: File, path: &Path) -> io::Result<Self> {
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(io::Error::other(format!(
                    "{} is locked by another writer",
                    path.display()
                )))
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(e),
        }
        Ok(Committer {
            file,
            at: 0,
            tail: Vec::new(),
        })
    }

    fn sync(&mut self) -> io::Result<()> {
        self.file.sync_data()
    }

    /// Writes `bytes` at the tail's offset: `bytes[..data_len]` is data, the rest the new tail.
    fn commit(&mut self, bytes: &[u8], data_len: usize, sync: bool) -> io::Result<()> {
        let old_end = self.at + self.tail.len() as u64;
        let r = self.file.write_all_at(bytes, self.at).and_then(|()| {
            let end = self.at + bytes.len() as u64;
            if end < old_end {
                self.file.set_len(end)?;
            }
            if sync {
                self.sync()?;
            }
            Ok(())
        });
        match r {
            Ok(()) => {
                self.at += data_len as u64;
                self.tail.clear();
                self.tail.extend_from_slice(&bytes[data_len..]);
            }
            Err(_) => {
                let _ = self.file.write_all_at(&self.tail, self.at);
                let _ = self.file.set_len(old_end);
            }
        }
        r
    }
}

/// The file's writer: in this process, or a helper process that outlives a SIGKILL of this one.
pub(crate) enum FileIo {
    Direct(Committer),
    Helper(Helper),
}

impl FileIo {
    /// Writes `file` (created at `path`) here, or through `helper` (a program that runs [`helper_main`]).
    pub fn open(file: File, path: &Path, helper: Option<&Path>) -> io::Result<Self> {
        match helper {
            None => Ok(FileIo::Direct(Committer::new(file, path)?)),
            Some(program) => {
                drop(file);
                Ok(FileIo::Helper(Helper::spawn(program, path)?))
            }
        }
    }

    /// Commits `bytes` (data first, `data_len` bytes of it, then the new tail), synced as `sync` says.
    pub fn commit(&mut self, bytes: &[u8], data_len: usize, sync: SyncMode) -> io::Result<()> {
        match self {
            FileIo::Direct(c) => c.commit(bytes, data_len, sync != SyncMode::Never),
            FileIo::Helper(h) => h.commit(bytes, data_len, sync),
        }
    }
}

/// A running `__bag-io` helper: commits go down its stdin, one status byte (and an error) come back.
pub(crate) struct Helper {
    child: Child,
    to: Option<ChildStdin>,
    from: ChildStdout,
    program: PathBuf,
}

const FRAME_HEADER: usize = 17;

impl Helper {
    fn spawn(program: &Path, path: &Path) -> io::Result<Self> {
        let mut child = Command::new(program)
            .arg(HELPER_ARG)
            .arg(path)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            // Out of the terminal's process group: Ctrl-C reaches this process, which then finishes the file
            // through the helper.
            .process_group(0)
            .spawn()
            .map_err(|e| {
                io::Error::new(
                    e.kind(),
                    format!("cannot start {} {HELPER_ARG}: {e}", program.display()),
                )
            })?;
        let to = child.stdin.take().expect("piped stdin");
        let from = child.stdout.take().expect("piped stdout");
        let mut h = Helper {
            child,
            to: Some(to),
            from,
            program: program.to_path_buf(),
        };
        // The first status answers the open (and the lock).
        h.status()?;
        Ok(h)
    }

    fn commit(&mut self, bytes: &[u8], data_len: usize, sync: SyncMode) -> io::Result<()> {
        let mut header = [0u8; FRAME_HEADER];
        header[..8].copy_from_slice(&(bytes.len() as u64).to_le_bytes());
        header[8..16].copy_from_slice(&(data_len as u64).to_le_bytes());
        header[16] = sync.byte();
        let to = self.to.as_mut().expect("helper input open until drop");
        let sent = to.write_all(&header).and_then(|()| to.write_all(bytes));
        if let Err(e) = sent {
            return Err(self.gone(e));
        }
        self.status()
    }

    /// Reads one status: `0`, or `1`, the OS error code (or -1) and a message.
    fn status(&mut self) -> io::Result<()> {
        let mut ok = [0u8; 1];
        if let Err(e) = self.from.read_exact(&mut ok) {
            return Err(self.gone(e));
        }
        if ok[0] == 0 {
            return Ok(());
        }
        let mut head = [0u8; 8];
        self.from.read_exact(&mut head).map_err(|e| self.gone(e))?;
        let code = i32::from_le_bytes(head[..4].try_into().expect("4 bytes"));
        let mut msg = vec![0u8; u32::from_le_bytes(head[4..].try_into().expect("4 bytes")) as usize];
        self.from.read_exact(&mut msg).map_err(|e| self.gone(e))?;
        Err(if code >= 0 && msg.is_empty() {
            io::Error::from_raw_os_error(code)
        } else if code >= 0 {
            io::Error::new(
                io::Error::from_raw_os_error(code).kind(),
                String::from_utf8_lossy(&msg).into_owned(),
            )
        } else {
            io::Error::other(String::from_utf8_lossy(&msg).into_owned())
        })
    }

    /// The error for a helper that stopped answering, with how it ended if it did.
    fn gone(&mut self, e: io::Error) -> io::Error {
        self.to = None;
        let how = match self.child.wait() {
            Ok(s) => s.to_string(),
            Err(w) => w.to_string(),
        };
        let what = if e.kind() == io::ErrorKind::UnexpectedEof {
            "exited without answering".to_string()
        } else {
            e.to_string()
        };
        io::Error::new(
            e.kind(),
            format!(
                "the write helper ({} {HELPER_ARG}) stopped: {what} ({how})",
                self.program.display()
            ),
        )
    }
}

impl Drop for Helper {
    /// Closing its input ends the helper once everything sent is on disk.
    fn drop(&mut self) {
        if self.to.take().is_some() {
            let _ = self.child.wait();
        }
    }
}

/// `__bag-io FILE`: applies the commits read from stdin to FILE, answering each on stdout.
pub fn helper_main(path: Option<&OsStr>) -> ExitCode {
    // Only the end of the input stops the helper (see the module's comment).
    for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP, libc::SIGQUIT] {
        // SAFETY: setting a signal to SIG_IGN installs no handler code.
        unsafe { libc::signal(sig, libc::SIG_IGN) };
    }
    let Some(path) = path.map(Path::new) else {
        eprintln!("usage: gearbox-sim {HELPER_ARG} FILE (started by the recorder)");
        return ExitCode::from(2);
    };
    let mut input = io::stdin().lock();
    let mut output = io::stdout().lock();
    let opened = File::options()
        .write(true)
        .open(path)
        .and_then(|f| Committer::new(f, path));
    let mut committer = match opened {
        Ok(c) => c,
        Err(e) => {
            let _ = answer(&mut output, Err(e), "");
            return ExitCode::FAILURE;
        }
    };
    if answer(&mut output, Ok(()), "").is_err() {
        return ExitCode::FAILURE;
    }
    let mut bytes = Vec::new();
    // A sync after an answer that failed: the answer to the next commit.
    let mut failed_sync = None;
    loop {
        let mut header = [0u8; FRAME_HEADER];
        // The end of the input, here or inside a frame, ends the helper; a partial frame is not a commit.
        if input.read_exact(&mut header).is_err() {
            return ExitCode::SUCCESS;
        }
        let len = u64::from_le_bytes(header[..8].try_into().expect("8 bytes")) as usize;
        let data_len = u64::from_le_bytes(header[8..16].try_into().expect("8 bytes")) as usize;
        if data_len > len {
            let _ = answer(
                &mut output,
                Err(io::Error::other("malformed commit (data past its end)")),
                "",
            );
            return ExitCode::FAILURE;
        }
        bytes.resize(len, 0);
        if input.read_exact(&mut bytes).is_err() {
            return ExitCode::SUCCESS;
        }
        let sync = SyncMode::of_byte(header[16]);
        let (r, context) = match failed_sync.take() {
            Some(e) => (Err(e), DEFERRED_SYNC_FAILED),
            None => (committer.commit(&bytes, data_len, sync == SyncMode::Before), ""),
        };
        let sync_after = r.is_ok() && sync == SyncMode::After;
        if answer(&mut output, r, context).is_err() {
            // The parent is gone; what it sent is on disk (and synced, if it asked).
            if sync_after {
                let _ = committer.sync();
            }
            return ExitCode::SUCCESS;
        }
        if sync_after {
            failed_sync = committer.sync().err();
        }
    }
}

/// What a commit refused for the failed sync of the one before it says:
/// the error would otherwise read as this commit's own.
const DEFERRED_SYNC_FAILED: &str = "fdatasync after the chunk before failed (this one was not written)";

/// Answers a commit: `0`, or `1`, the OS error code (or -1) and a message,
/// empty for a bare OS error (the parent rebuilds it from the code), else
/// `context` and the error.
fn answer(out: &mut impl Write, r: io::Result<()>, context: &str) -> io::Result<()> {
    match r {
        Ok(()) => out.write_all(&[0])?,
        Err(e) => {
            let code = e.raw_os_error();
            let msg = match (code, context) {
                (Some(_), "") => String::new(),
                (None, "") => e.to_string(),
                (_, c) => format!("{c}: {e}"),
            };
            out.write_all(&[1])?;
            out.write_all(&code.unwrap_or(-1).to_le_bytes())?;
            out.write_all(&(msg.len() as u32).to_le_bytes())?;
            out.write_all(msg.as_bytes())?;
        }
    }
    out.flush()
}
