//! Safe file writing and reading for every output and input of tcs.
//!
//! - An output file is written to a unique temporary file created
//!   exclusively in the target folder (`tempfile`), then renamed over the
//!   final name: a reader never sees half a file, two processes never share
//!   a temporary name, and nothing is written through a link planted at a
//!   fixed temporary name.
//! - A final name that is a symbolic link (or anything but a regular file)
//!   is refused, never followed.
//! - The append-only journal is opened with `O_NOFOLLOW`.
//! - Inputs are read only from regular files, up to a size limit, so
//!   `/dev/zero` or a FIFO cannot hang or exhaust memory.
//! - A JSON-lines journal (`runs.jsonl`, a study's or an envelope's) is
//!   read one line at a time by [`JournalLines`], each line at most
//!   [`MAX_LINE_BYTES`]: a planted file of one endless line cannot exhaust
//!   memory, and every reader sees the same lines, torn last line included.
//! - [`DirLock`] is an advisory `flock` on `DIR/.tcs.lock` holding the pid.

use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use tcs_core::{Classified, ErrorKind};

/// Name of the lock file in an output folder.
pub const LOCK_FILE: &str = ".tcs.lock";

/// Why a file could not be read or written safely.
#[derive(Debug, thiserror::Error)]
pub enum FsError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    /// A symbolic link where tcs writes or reads one of its files.
    #[error("{}: is a symbolic link; tcs never writes or reads its files through a link: remove it", path.display())]
    Symlink { path: PathBuf },
    #[error("{}: not a regular file", path.display())]
    NotRegular { path: PathBuf },
    #[error("{}: larger than the limit of {limit_bytes} bytes", path.display())]
    TooLarge { path: PathBuf, limit_bytes: u64 },
    #[error("{}: the output folder is in use by another tcs process (pid {pid}); wait for it or use another --out", path.display())]
    Locked { path: PathBuf, pid: String },
    /// A line of a JSON-lines journal longer than [`MAX_LINE_BYTES`].
    #[error("{}:{line}: a line longer than {MAX_LINE_BYTES} bytes: not a tcs journal", path.display())]
    LineTooLong { path: PathBuf, line: u64 },
}

impl Classified for FsError {
    /// Bad input (a planted link, a device, a huge file), a folder held by
    /// another process, or an I/O failure.
    fn kind(&self) -> ErrorKind {
        match self {
            FsError::Symlink { .. }
            | FsError::NotRegular { .. }
            | FsError::TooLarge { .. }
            | FsError::LineTooLong { .. } => ErrorKind::BadInput,
            FsError::Locked { .. } => ErrorKind::Locked,
            FsError::Io { .. } => ErrorKind::Io,
        }
    }
}

fn io(path: &Path, source: std::io::Error) -> FsError {
    FsError::Io { path: path.to_path_buf(), source }
}

/// Refuses `path` when it exists and is not a regular file (a link, a
/// folder, a device). A missing path is fine.
pub fn check_target(path: &Path) -> Result<(), FsError> {
    match fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => Err(FsError::Symlink { path: path.to_path_buf() }),
        Ok(m) if !m.is_file() => Err(FsError::NotRegular { path: path.to_path_buf() }),
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(io(path, e)),
    }
}

/// Refuses `path` when it exists and is not a real folder (a link to one
/// included). A missing path is fine.
pub fn check_target_dir(path: &Path) -> Result<(), FsError> {
    match fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => Err(FsError::Symlink { path: path.to_path_buf() }),
        Ok(m) if !m.is_dir() => Err(FsError::NotRegular { path: path.to_path_buf() }),
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(io(path, e)),
    }
}

/// The entries of `dir` that are neither tcs's lock file nor one of its
/// temporaries nor accepted by `ours` (given the name and whether it is a
/// folder), sorted; none when `dir` does not exist. A writer that finds
/// one in a folder without its manifest is looking at a folder of the
/// user's and must not write there (nothing tcs did not write is ever
/// replaced).
pub fn foreign_entries(dir: &Path, ours: impl Fn(&str, bool) -> bool) -> Result<Vec<String>, FsError> {
    let entries = match fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io(dir, e)),
    };
    let mut out = Vec::new();
    for e in entries {
        let e = e.map_err(|e| io(dir, e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let is_dir = e.file_type().map_err(|err| io(&e.path(), err))?.is_dir();
        let temporary = name.starts_with(".tcs-") && name.contains(".tmp");
        if name != LOCK_FILE && !temporary && !ours(&name, is_dir) {
            out.push(name);
        }
    }
    out.sort();
    Ok(out)
}

/// Refuses if any of `names` in `dir` is a link or not a regular file.
pub fn check_targets(dir: &Path, names: &[&str]) -> Result<(), FsError> {
    names.iter().try_for_each(|n| check_target(&dir.join(n)))
}

/// Temporary files with the permissions of a plain `create` (0666 less the
/// umask), not tempfile's private 0600: outputs on a shared cluster stay
/// readable by the group as before.
fn builder() -> tempfile::Builder<'static, 'static> {
    let mut b = tempfile::Builder::new();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        b.permissions(fs::Permissions::from_mode(0o666));
    }
    b
}

fn parent(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Writes `path` through `f` on a unique temporary file in the same folder,
/// then renames it into place. The temporary file is removed on any error.
pub fn write_with(path: &Path, f: impl FnOnce(&mut BufWriter<&File>) -> std::io::Result<()>) -> Result<(), FsError> {
    check_target(path)?;
    let dir = parent(path);
    let stem = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    // The suffix keeps the extension (an image encoder picks its format by it).
    let ext = path.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    let tmp = builder()
        .prefix(&format!("{}{stem}.", temp_prefix()))
        .suffix(&format!(".tmp{ext}"))
        .tempfile_in(dir)
        .map_err(|e| io(dir, e))?;
    {
        let mut w = BufWriter::new(tmp.as_file());
        f(&mut w).map_err(|e| io(path, e))?;
        w.flush().map_err(|e| io(path, e))?;
    }
    tmp.as_file().sync_data().map_err(|e| io(path, e))?;
    check_target(path)?;
    tmp.persist(path).map_err(|e| io(path, e.error))?;
    Ok(())
}

/// Writes `bytes` to `path` atomically (see [`write_with`]).
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), FsError> {
    write_with(path, |w| w.write_all(bytes))
}

/// A unique temporary path with `path`'s extension in its folder, for
/// writers that need a path (an image encoder); [`persist`] renames it.
pub fn temp_path_for(path: &Path) -> Result<tempfile::TempPath, FsError> {
    check_target(path)?;
    let dir = parent(path);
    let ext = path.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    let tmp = builder().prefix(&temp_prefix()).suffix(&format!(".tmp{ext}")).tempfile_in(dir);
    Ok(tmp.map_err(|e| io(dir, e))?.into_temp_path())
}

/// The start of every temporary file's name: `.tcs-HOST-PID-`, so that a
/// later writer can tell a temporary of a process that is gone (killed
/// mid-write) from one being written now ([`remove_stale_temporaries`]).
fn temp_prefix() -> String {
    format!(".tcs-{}-{}-", host_tag(), std::process::id())
}

/// This machine's name, reduced to `[A-Za-z0-9]` and at most 32 characters
/// (`unknown` where it cannot be read): part of a temporary file's name.
fn host_tag() -> String {
    #[cfg(unix)]
    {
        let mut buf = [0u8; 256];
        // SAFETY: gethostname writes at most buf.len() bytes into buf.
        let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
        if rc == 0 {
            let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
            let tag: String =
                buf[..end].iter().map(|&b| b as char).filter(char::is_ascii_alphanumeric).take(32).collect();
            if !tag.is_empty() {
                return tag;
            }
        }
    }
    "unknown".into()
}

/// A temporary older than this is stale whoever wrote it (a writer on
/// another machine of a shared file system, whose process cannot be
/// asked): tcs writes each file in one go, in far less.
const STALE_TEMPORARY_S: u64 = 3600;

/// How deep below a locked folder stale temporaries are looked for: its
/// own files, `figures/`, and `runs/run-N/` of a campaign's reruns.
const SWEEP_DEPTH: usize = 2;
/// Entries a sweep looks at, at most (a folder of a million files is not
/// listed whole each time its lock is taken).
const SWEEP_ENTRIES: usize = 100_000;

/// Removes the temporary files that killed tcs processes left in `dir`
/// and in its folders down to [`SWEEP_DEPTH`] (never through a link):
/// names of tcs's pattern (`.tcs-HOST-PID-….tmp…`) whose process on this
/// host is gone, or that are older than an hour. A live writer's
/// temporary is never touched, nor a name of another pattern. Called with
/// the folder's lock held; returns how many it removed. Errors are
/// ignored (a file another cleaner removed first, a folder not ours to
/// list).
pub fn remove_stale_temporaries(dir: &Path) -> usize {
    let mut budget = SWEEP_ENTRIES;
    sweep(dir, SWEEP_DEPTH, &mut budget)
}

fn sweep(dir: &Path, depth: usize, budget: &mut usize) -> usize {
    let Ok(entries) = fs::read_dir(dir) else { return 0 };
    let (host, me) = (host_tag(), std::process::id());
    let mut removed = 0;
    for e in entries.flatten() {
        if *budget == 0 {
            break;
        }
        *budget -= 1;
        let name = e.file_name().to_string_lossy().into_owned();
        let Ok(meta) = fs::symlink_metadata(e.path()) else { continue };
        if meta.is_dir() && depth > 0 {
            removed += sweep(&e.path(), depth - 1, budget);
            continue;
        }
        if !meta.is_file() || !name.contains(".tmp") {
            continue;
        }
        let old = meta.modified().ok().and_then(|m| m.elapsed().ok()).is_some_and(|a| a.as_secs() > STALE_TEMPORARY_S);
        let Some(rest) = name.strip_prefix(".tcs-") else { continue };
        let mut parts = rest.splitn(3, '-');
        let (h, pid) = (parts.next().unwrap_or(""), parts.next().and_then(|p| p.parse::<u32>().ok()));
        let stale = match pid {
            Some(pid) if h == host && pid == me => false,
            Some(pid) if h == host => old || !process_alive(pid),
            _ => old,
        };
        if stale && fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Whether a process `pid` runs on this machine (a signal 0 reaches it,
/// or it exists but belongs to another user).
fn process_alive(pid: u32) -> bool {
    #[cfg(unix)]
    {
        let Ok(pid) = libc::pid_t::try_from(pid) else { return false };
        // SAFETY: kill with signal 0 only checks that the process exists.
        let rc = unsafe { libc::kill(pid, 0) };
        rc == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
    }
    #[cfg(not(unix))]
    {
        let _ = pid;
        true
    }
}

/// Renames a temporary path from [`temp_path_for`] over `path`.
pub fn persist(tmp: tempfile::TempPath, path: &Path) -> Result<(), FsError> {
    check_target(path)?;
    tmp.persist(path).map_err(|e| io(path, e.error))
}

#[cfg(unix)]
fn nofollow(o: &mut OpenOptions) -> &mut OpenOptions {
    use std::os::unix::fs::OpenOptionsExt;
    o.custom_flags(libc::O_NOFOLLOW)
}
#[cfg(not(unix))]
fn nofollow(o: &mut OpenOptions) -> &mut OpenOptions {
    o
}

fn open_error(path: &Path, e: std::io::Error) -> FsError {
    #[cfg(unix)]
    if e.raw_os_error() == Some(libc::ELOOP) {
        return FsError::Symlink { path: path.to_path_buf() };
    }
    io(path, e)
}

/// Opens (creating) an append-only file without following a link.
pub fn open_append(path: &Path) -> Result<File, FsError> {
    check_target(path)?;
    let f = nofollow(OpenOptions::new().create(true).append(true)).open(path).map_err(|e| open_error(path, e))?;
    regular(&f, path)?;
    Ok(f)
}

/// Opens one of tcs's own files for reading without following a link;
/// `None` when it does not exist.
pub fn open_own(path: &Path) -> Result<Option<File>, FsError> {
    #[cfg(unix)]
    let flags = {
        use std::os::unix::fs::OpenOptionsExt;
        let mut o = OpenOptions::new();
        o.read(true).custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK);
        o
    };
    #[cfg(not(unix))]
    let flags = {
        let mut o = OpenOptions::new();
        o.read(true);
        o
    };
    match flags.open(path) {
        Ok(f) => {
            regular(&f, path)?;
            Ok(Some(f))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            // A dangling link is NotFound for open() but still a link.
            check_target(path)?;
            Ok(None)
        }
        Err(e) => Err(open_error(path, e)),
    }
}

fn regular(f: &File, path: &Path) -> Result<(), FsError> {
    let m = f.metadata().map_err(|e| io(path, e))?;
    if m.is_file() {
        Ok(())
    } else {
        Err(FsError::NotRegular { path: path.to_path_buf() })
    }
}

/// Reads a whole input file: a regular file (links to one are fine: the
/// user named it), at most `limit_bytes`.
pub fn read_limited(path: &Path, limit_bytes: u64) -> Result<Vec<u8>, FsError> {
    // O_NONBLOCK: opening a FIFO must not wait for a writer (a hang); it
    // changes nothing for a regular file, and anything else is refused.
    let mut o = OpenOptions::new();
    o.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        o.custom_flags(libc::O_NONBLOCK);
    }
    let f = o.open(path).map_err(|e| io(path, e))?;
    regular(&f, path)?;
    let mut buf = Vec::new();
    f.take(limit_bytes.saturating_add(1)).read_to_end(&mut buf).map_err(|e| io(path, e))?;
    if buf.len() as u64 > limit_bytes {
        return Err(FsError::TooLarge { path: path.to_path_buf(), limit_bytes });
    }
    Ok(buf)
}

/// Reads one of tcs's own output files (no link followed, size limit);
/// `None` when it does not exist.
/// Whether the file at `path` (no link followed) begins with `start`:
/// `None` when there is none. How a writer tells a file it wrote before
/// from a user's file of the same name, which it must not replace.
pub fn begins_with(path: &Path, start: &[u8]) -> Result<Option<bool>, FsError> {
    let Some(f) = open_own(path)? else { return Ok(None) };
    let mut first = Vec::with_capacity(start.len());
    f.take(start.len() as u64).read_to_end(&mut first).map_err(|e| io(path, e))?;
    Ok(Some(first == start))
}

pub fn read_own(path: &Path, limit_bytes: u64) -> Result<Option<Vec<u8>>, FsError> {
    let Some(f) = open_own(path)? else { return Ok(None) };
    let mut buf = Vec::new();
    f.take(limit_bytes.saturating_add(1)).read_to_end(&mut buf).map_err(|e| io(path, e))?;
    if buf.len() as u64 > limit_bytes {
        return Err(FsError::TooLarge { path: path.to_path_buf(), limit_bytes });
    }
    Ok(Some(buf))
}

/// The longest line tcs reads from a JSON-lines journal: 64 MiB, more
/// than any record of an accepted input makes (a record is about 2 kB; its
/// drawn values, a name and a number each, come from an input file of at
/// most 16 MiB, [`crate::limits::MAX_INPUT_BYTES`]), so that a journal tcs
/// wrote always reads back, and a planted one cannot exhaust memory.
pub const MAX_LINE_BYTES: u64 = 64 * 1024 * 1024;

/// One of tcs's JSON-lines journals, read one line at a time (opened like
/// [`open_own`]: no link followed, a regular file only). The one reader of
/// every journal: the campaign's `runs.jsonl`, a study's, an envelope's
/// `probes.jsonl`.
pub struct JournalLines {
    reader: std::io::BufReader<File>,
    path: PathBuf,
    line: Vec<u8>,
    no: u64,
    offset: u64,
}

/// A line of a journal, as [`JournalLines::next_line`] gives it.
pub struct Line<'a> {
    /// 1-based line number (for messages: `file:line`).
    pub no: u64,
    /// Byte offset of the line's start in the file.
    pub offset: u64,
    /// The line's bytes, its newline included when complete.
    pub bytes: &'a [u8],
    /// False for a last line without its newline: a write cut off.
    pub complete: bool,
}

impl Line<'_> {
    /// Nothing but white space (a blank line, which readers skip).
    pub fn is_blank(&self) -> bool {
        self.bytes.iter().all(u8::is_ascii_whitespace)
    }
}

impl JournalLines {
    /// Opens the journal at `path`; `None` when it does not exist.
    pub fn open(path: &Path) -> Result<Option<Self>, FsError> {
        Ok(open_own(path)?.map(|f| Self {
            reader: std::io::BufReader::new(f),
            path: path.to_path_buf(),
            line: Vec::new(),
            no: 0,
            offset: 0,
        }))
    }

    /// The next line, `None` at the end of the file. A line longer than
    /// [`MAX_LINE_BYTES`] is [`FsError::LineTooLong`], read no further.
    pub fn next_line(&mut self) -> Result<Option<Line<'_>>, FsError> {
        use std::io::BufRead;
        self.line.clear();
        let n = (&mut self.reader)
            .take(MAX_LINE_BYTES + 1)
            .read_until(b'\n', &mut self.line)
            .map_err(|e| io(&self.path, e))?;
        if n == 0 {
            return Ok(None);
        }
        self.no += 1;
        if n as u64 > MAX_LINE_BYTES {
            return Err(FsError::LineTooLong { path: self.path.clone(), line: self.no });
        }
        let offset = self.offset;
        self.offset += n as u64;
        let complete = self.line.last() == Some(&b'\n');
        Ok(Some(Line { no: self.no, offset, bytes: &self.line, complete }))
    }

    /// Whether nothing but white space follows the last line read (read in
    /// blocks, stopping at the first other byte): a damaged line with only
    /// this after it is a torn last write, not a damaged journal.
    pub fn rest_is_blank(&mut self) -> Result<bool, FsError> {
        use std::io::BufRead;
        loop {
            let buf = self.reader.fill_buf().map_err(|e| io(&self.path, e))?;
            if buf.is_empty() {
                return Ok(true);
            }
            if !buf.iter().all(u8::is_ascii_whitespace) {
                return Ok(false);
            }
            let n = buf.len();
            self.reader.consume(n);
        }
    }

    /// The journal's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// An advisory exclusive lock on an output folder, released on drop.
#[derive(Debug)]
pub struct DirLock {
    _file: File,
}

impl DirLock {
    /// Takes the lock on `dir` (created if needed) without waiting; the
    /// error names the pid written by the holder.
    pub fn acquire(dir: &Path) -> Result<Self, FsError> {
        // The folder itself must not be a link (links above it, a scratch
        // space mounted through one, are the user's path and followed).
        check_target_dir(dir)?;
        fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        let path = dir.join(LOCK_FILE);
        check_target(&path)?;
        let mut f = nofollow(OpenOptions::new().read(true).write(true).create(true).truncate(false))
            .open(&path)
            .map_err(|e| open_error(&path, e))?;
        regular(&f, &path)?;
        #[cfg(unix)]
        {
            use std::os::unix::io::AsRawFd;
            // SAFETY: flock on a file descriptor this function owns.
            let rc = unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
            if rc != 0 {
                let e = std::io::Error::last_os_error();
                if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
                    let mut pid = String::new();
                    let _ = (&f).take(64).read_to_string(&mut pid);
                    let pid = pid.trim();
                    return Err(FsError::Locked {
                        path,
                        pid: if pid.is_empty() { "unknown".into() } else { pid.to_string() },
                    });
                }
                return Err(io(&path, e));
            }
        }
        f.set_len(0).map_err(|e| io(&path, e))?;
        f.seek(SeekFrom::Start(0)).map_err(|e| io(&path, e))?;
        writeln!(f, "{}", std::process::id()).map_err(|e| io(&path, e))?;
        // Holding the lock, no other writer of this folder runs: what a
        // killed one left half-written goes (a dry run's partial samples
        // could be gigabytes).
        remove_stale_temporaries(dir);
        Ok(Self { _file: f })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tcs-fsio-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    /// A temporary of a process that is gone goes when the lock is taken;
    /// one of this process (a live writer) and a file of the user's stay.
    /// (A pid above the kernel's pid_max, 2^22, exists nowhere.)
    #[test]
    fn the_lock_removes_temporaries_of_dead_writers_only() {
        let d = tmp("stale");
        let host = host_tag();
        let dead = d.join(format!(".tcs-{host}-4194305-samples.jsonl.abc123.tmp.jsonl"));
        let live = d.join(format!(".tcs-{host}-{}-runs.jsonl.abc123.tmp.jsonl", std::process::id()));
        let other_host = d.join(".tcs-elsewhere-4194305-runs.jsonl.abc123.tmp.jsonl");
        let users = d.join(".notes.tmp");
        for p in [&dead, &live, &other_host, &users] {
            fs::write(p, "x").unwrap();
        }
        let _held = DirLock::acquire(&d).unwrap();
        assert!(!dead.exists(), "a dead writer's temporary stays");
        assert!(live.exists() && other_host.exists() && users.exists());
        // A real temporary carries the prefix.
        let t = temp_path_for(&d.join("x.png")).unwrap();
        let name = t.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with(&format!(".tcs-{host}-{}-", std::process::id())), "{name}");
    }

    #[test]
    fn write_refuses_a_link_and_leaves_its_target_alone() {
        let d = tmp("link");
        fs::write(d.join("victim.txt"), "keep").unwrap();
        std::os::unix::fs::symlink(d.join("victim.txt"), d.join("out.json")).unwrap();
        let e = write_file(&d.join("out.json"), b"x").unwrap_err();
        assert!(matches!(e, FsError::Symlink { .. }), "{e}");
        assert!(e.to_string().contains("out.json: is a symbolic link"), "{e}");
        assert_eq!(fs::read_to_string(d.join("victim.txt")).unwrap(), "keep");
        // No temporary file left behind.
        assert_eq!(fs::read_dir(&d).unwrap().count(), 2);
    }

    #[test]
    fn append_refuses_a_dangling_link() {
        let d = tmp("dangling");
        std::os::unix::fs::symlink(d.join("elsewhere"), d.join("runs.jsonl")).unwrap();
        let e = open_append(&d.join("runs.jsonl")).unwrap_err();
        assert!(matches!(e, FsError::Symlink { .. }), "{e}");
        assert!(!d.join("elsewhere").exists());
        assert!(matches!(open_own(&d.join("runs.jsonl")), Err(FsError::Symlink { .. })));
    }

    #[test]
    fn write_replaces_a_regular_file() {
        let d = tmp("replace");
        write_file(&d.join("a.json"), b"one").unwrap();
        write_file(&d.join("a.json"), b"two").unwrap();
        assert_eq!(fs::read_to_string(d.join("a.json")).unwrap(), "two");
        assert_eq!(fs::read_dir(&d).unwrap().count(), 1);
    }

    #[test]
    fn read_limited_refuses_devices_fifos_and_big_files() {
        let e = read_limited(Path::new("/dev/zero"), 1024).unwrap_err();
        assert!(matches!(e, FsError::NotRegular { .. }), "{e}");
        let d = tmp("fifo");
        let fifo = d.join("f.json");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: mkfifo on a NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        // Returns at once (no writer needed), refused.
        let e = read_limited(&fifo, 1024).unwrap_err();
        assert!(matches!(e, FsError::NotRegular { .. }), "{e}");
        assert!(matches!(open_own(&fifo), Err(FsError::NotRegular { .. })));
        let d = tmp("big");
        fs::write(d.join("big"), vec![b' '; 2000]).unwrap();
        let e = read_limited(&d.join("big"), 1000).unwrap_err();
        assert_eq!(e.to_string(), format!("{}: larger than the limit of 1000 bytes", d.join("big").display()));
        assert_eq!(read_limited(&d.join("big"), 2000).unwrap().len(), 2000);
    }

    #[test]
    fn journal_lines_are_numbered_bounded_and_torn_at_the_end() {
        let d = tmp("lines");
        let p = d.join("j.jsonl");
        fs::write(&p, b"{\"a\":1}\n\n{\"b\":2}\n{\"c\"").unwrap();
        let mut j = JournalLines::open(&p).unwrap().unwrap();
        let mut seen = Vec::new();
        while let Some(l) = j.next_line().unwrap() {
            seen.push((l.no, l.offset, l.bytes.to_vec(), l.complete, l.is_blank()));
        }
        assert_eq!(
            seen,
            vec![
                (1, 0, b"{\"a\":1}\n".to_vec(), true, false),
                (2, 8, b"\n".to_vec(), true, true),
                (3, 9, b"{\"b\":2}\n".to_vec(), true, false),
                (4, 17, b"{\"c\"".to_vec(), false, false),
            ]
        );
        assert!(JournalLines::open(&d.join("missing.jsonl")).unwrap().is_none());
        // What follows a damaged line decides whether it was the last write.
        fs::write(&p, b"x\n \n\t\n").unwrap();
        let mut j = JournalLines::open(&p).unwrap().unwrap();
        j.next_line().unwrap();
        assert!(j.rest_is_blank().unwrap());
        fs::write(&p, b"x\n \n{}\n").unwrap();
        let mut j = JournalLines::open(&p).unwrap().unwrap();
        j.next_line().unwrap();
        assert!(!j.rest_is_blank().unwrap());
        // One line of MAX_LINE_BYTES + 1 bytes without a newline: refused
        // after reading at most that much, naming the line.
        let f = File::create(&p).unwrap();
        f.set_len(MAX_LINE_BYTES + 1).unwrap();
        let mut j = JournalLines::open(&p).unwrap().unwrap();
        let e = j.next_line().err().unwrap();
        assert_eq!(e.kind(), ErrorKind::BadInput);
        assert_eq!(e.to_string(), format!("{}:1: a line longer than 67108864 bytes: not a tcs journal", p.display()));
        // A line of exactly the limit is read.
        let mut big = vec![b' '; MAX_LINE_BYTES as usize - 1];
        big.push(b'\n');
        fs::write(&p, &big).unwrap();
        let mut j = JournalLines::open(&p).unwrap().unwrap();
        assert!(j.next_line().unwrap().unwrap().complete);
        assert!(j.next_line().unwrap().is_none());
    }

    #[test]
    fn second_lock_names_the_holder() {
        let d = tmp("lock");
        let _held = DirLock::acquire(&d).unwrap();
        // flock locks belong to the open file description: a second open in
        // the same process conflicts like another process would.
        let e = DirLock::acquire(&d).unwrap_err();
        assert!(e.to_string().contains(&format!("pid {}", std::process::id())), "{e}");
        drop(_held);
        DirLock::acquire(&d).unwrap();
    }
}
