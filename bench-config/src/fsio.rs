//! The one way hivc-bench touches files (every crate of it goes through here; a test greps
//! the tree for anything else).
//!
//! - Reads: regular files only (a FIFO, a device or a folder is refused before a byte is
//!   read; the open is non-blocking so that a FIFO cannot hang it), at most the cap of the
//!   file's kind, with the path and the reason in the error. `read_inside` also refuses a
//!   symbolic link (what must belong to its folder: a shard's CSV).
//! - Writes: a new temp file in the destination folder, created with O_EXCL | O_NOFOLLOW,
//!   written, synced and renamed over the destination (a rename replaces a link, it never
//!   writes through one); an existing file's permissions are kept; the folder is synced.
//! - Folders: created one component at a time; an existing component that is a symbolic
//!   link is refused for the folders the bench creates inside its own outputs (`subdir`).

use std::fs::{self, File, OpenOptions};
use std::io::{self, Read, Write};
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Largest configuration or trajectory file read (a profile is a few KiB; this refuses
/// mistakes without reading them).
pub const MAX_CONFIG_BYTES: u64 = 64 << 20;

/// What a file is, for its size cap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A profile, a bench or plant file (TOML).
    Config,
    /// An EDS or DCF.
    Eds,
    /// A trajectory CSV of a profile.
    Trajectory,
    /// A manifest or summary (JSON).
    Summary,
    /// A run log (CSV, plain or gzip, as stored).
    RunLog,
    /// A CAN log in candump's format (`run --candump`, `candump -L`).
    CanLog,
    /// A short system file (`/proc/...`).
    System,
}

impl Kind {
    /// The most bytes a file of this kind may have.
    pub fn cap_bytes(self) -> u64 {
        match self {
            Kind::Config => MAX_CONFIG_BYTES,
            Kind::Eds => 16 << 20,
            Kind::Trajectory => MAX_CONFIG_BYTES,
            Kind::Summary => 64 << 20,
            Kind::RunLog => 4 << 30,
            // a replay holds the frames in memory, about six times the log's bytes: 1 GiB is
            // some 50 minutes of a 1 kHz run
            Kind::CanLog => 1 << 30,
            Kind::System => 64 << 10,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Kind::Config => "configuration or trajectory file",
            Kind::Eds => "EDS/DCF file",
            Kind::Trajectory => "trajectory",
            Kind::Summary => "manifest or summary",
            Kind::RunLog => "run log",
            Kind::CanLog => "CAN log",
            Kind::System => "system file",
        }
    }
}

/// A file that cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("{}: {what}, not a regular file; a {kind} must be one", path.display())]
    NotRegular {
        path: PathBuf,
        what: &'static str,
        kind: &'static str,
    },
    #[error("{}: a symbolic link, refused here (the file must be inside its folder)", path.display())]
    Link { path: PathBuf },
    #[error("{}: more than {cap} bytes, the most a {kind} may have", path.display())]
    TooBig {
        path: PathBuf,
        cap: u64,
        kind: &'static str,
    },
    #[error("{}: not UTF-8 text (byte {at})", path.display())]
    NotText { path: PathBuf, at: usize },
}

impl FileError {
    fn io(path: &Path, source: io::Error) -> Self {
        FileError::Io {
            path: path.into(),
            source,
        }
    }

    /// The message without the path (for errors that name the file themselves).
    pub fn reason(&self) -> String {
        let full = self.to_string();
        let path = match self {
            FileError::Io { path, .. }
            | FileError::NotRegular { path, .. }
            | FileError::Link { path }
            | FileError::TooBig { path, .. }
            | FileError::NotText { path, .. } => path,
        };
        full.strip_prefix(&format!("{}: ", path.display()))
            .map_or(full.clone(), str::to_string)
    }

    /// As an I/O error (its OS error kept, so that a full disk is still ENOSPC).
    pub fn into_io(self) -> io::Error {
        match self {
            FileError::Io { source, .. } => source,
            e => io::Error::other(e.to_string()),
        }
    }
}

fn file_type_name(m: &fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = m.file_type();
    if t.is_dir() {
        "a folder"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_char_device() || t.is_block_device() {
        "a device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a plain file"
    }
}

fn open_regular(path: &Path, kind: Kind, follow: bool) -> Result<File, FileError> {
    let flags = libc::O_NONBLOCK | libc::O_CLOEXEC | if follow { 0 } else { libc::O_NOFOLLOW };
    let f = OpenOptions::new()
        .read(true)
        .custom_flags(flags)
        .open(path)
        .map_err(|e| match e.raw_os_error() {
            Some(libc::ELOOP) if !follow => FileError::Link { path: path.into() },
            _ => FileError::io(path, e),
        })?;
    let m = f.metadata().map_err(|e| FileError::io(path, e))?;
    if !m.is_file() {
        return Err(FileError::NotRegular {
            path: path.into(),
            what: file_type_name(&m),
            kind: kind.name(),
        });
    }
    if m.len() > kind.cap_bytes() {
        return Err(too_big(path, kind));
    }
    Ok(f)
}

fn too_big(path: &Path, kind: Kind) -> FileError {
    FileError::TooBig {
        path: path.into(),
        cap: kind.cap_bytes(),
        kind: kind.name(),
    }
}

/// Opens a regular file of `kind` that is not a symbolic link, for a streamed read that
/// stops at the kind's cap.
pub fn open_inside(path: &Path, kind: Kind) -> Result<io::Take<File>, FileError> {
    Ok(open_regular(path, kind, false)?.take(kind.cap_bytes()))
}

fn read_all(path: &Path, kind: Kind, f: File) -> Result<Vec<u8>, FileError> {
    let mut bytes = Vec::new();
    f.take(kind.cap_bytes() + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| FileError::io(path, e))?;
    if bytes.len() as u64 > kind.cap_bytes() {
        return Err(too_big(path, kind));
    }
    Ok(bytes)
}

/// The bytes of a regular file of `kind` (a link to one is followed).
pub fn read(path: &Path, kind: Kind) -> Result<Vec<u8>, FileError> {
    read_all(path, kind, open_regular(path, kind, true)?)
}

/// The text of a regular file of `kind`.
pub fn read_text(path: &Path, kind: Kind) -> Result<String, FileError> {
    text(path, read(path, kind)?)
}

/// The text of a regular file of `kind` that is not a symbolic link.
pub fn read_text_inside(path: &Path, kind: Kind) -> Result<String, FileError> {
    text(
        path,
        read_all(path, kind, open_regular(path, kind, false)?)?,
    )
}

fn text(path: &Path, bytes: Vec<u8>) -> Result<String, FileError> {
    String::from_utf8(bytes).map_err(|e| FileError::NotText {
        path: path.into(),
        at: e.utf8_error().valid_up_to(),
    })
}

/// Creates a file that must not exist yet, never through a symbolic link.
pub fn create_new(path: &Path) -> io::Result<File> {
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .mode(0o644)
        .open(path)
}

/// Opens (creating if needed) a lock file, never through a symbolic link.
pub fn open_lock(path: &Path) -> io::Result<File> {
    OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .mode(0o644)
        .open(path)
}

/// Opens an existing regular file read-only to `flock` it (nothing is created), never through
/// a symbolic link and never blocking on a FIFO.
pub fn open_file_lock(path: &Path) -> io::Result<File> {
    let f = OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK | libc::O_CLOEXEC)
        .open(path)?;
    if !f.metadata()?.is_file() {
        return Err(io::Error::other("not a regular file"));
    }
    Ok(f)
}

/// Opens an existing file or device for writing (a kernel interface such as
/// `/dev/cpu_dma_latency`); nothing is created.
pub fn open_existing_for_write(path: &Path) -> io::Result<File> {
    OpenOptions::new()
        .write(true)
        .custom_flags(libc::O_CLOEXEC)
        .open(path)
}

static TEMP_SEQ: AtomicU64 = AtomicU64::new(0);

/// A temp name in `dir` that nothing else uses: the destination's name, the process and a
/// sequence number (created with O_EXCL: a planted file of that name makes the next one).
fn temp_file(dir: &Path, name: &str) -> io::Result<(PathBuf, File)> {
    loop {
        let n = TEMP_SEQ.fetch_add(1, Ordering::Relaxed);
        let p = dir.join(format!(".{name}.{}.{n}.tmp", std::process::id()));
        match create_new(&p) {
            Ok(f) => return Ok((p, f)),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists && n < 1 << 20 => continue,
            Err(e) => return Err(e),
        }
    }
}

/// A file path's name and its folder (`.` for a bare name).
fn name_and_dir(path: &Path) -> io::Result<(&str, &Path)> {
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| io::Error::other("no file name"))?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    Ok((name, dir))
}

/// Writes `bytes` to `path` atomically (see the module's doc); an existing file's
/// permissions are kept.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    let err = |e| FileError::io(path, e);
    let (name, dir) = name_and_dir(path).map_err(err)?;
    let mode = fs::symlink_metadata(path)
        .ok()
        .filter(|m| m.is_file())
        .map(|m| m.permissions().mode() & 0o7777);
    let (tmp, mut f) = temp_file(dir, name).map_err(err)?;
    let r = (|| {
        if let Some(mode) = mode {
            f.set_permissions(fs::Permissions::from_mode(mode))?;
        }
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)?;
        File::open(dir).and_then(|d| d.sync_all())
    })();
    if r.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    r.map_err(err)
}

/// Writes `bytes` to `path`, which must not exist (not even when it appears while this
/// writes): a temp file, synced, then linked to `path` (which fails on an existing name,
/// where a rename would replace it) and the temp name removed.
pub fn write_new(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    let err = |e| FileError::io(path, e);
    let (name, dir) = name_and_dir(path).map_err(err)?;
    let (tmp, mut f) = temp_file(dir, name).map_err(err)?;
    let r = (|| {
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::hard_link(&tmp, path)?;
        File::open(dir).and_then(|d| d.sync_all())
    })();
    let _ = fs::remove_file(&tmp);
    r.map_err(err)
}

/// Renames the folder `from` to `to` (which must not exist, or be an empty folder: the
/// kernel refuses a folder with anything in it).
pub fn rename_dir(from: &Path, to: &Path) -> Result<(), FileError> {
    fs::rename(from, to).map_err(|e| FileError::io(to, e))
}

/// Creates `path` and its missing parents (the user's own folders above may be links).
pub fn create_dirs(path: &Path) -> Result<(), FileError> {
    fs::create_dir_all(path).map_err(|e| FileError::io(path, e))?;
    let m = fs::symlink_metadata(path).map_err(|e| FileError::io(path, e))?;
    if m.file_type().is_symlink() {
        return Err(FileError::Link { path: path.into() });
    }
    Ok(())
}

/// The folder `name` inside `base` (one component, no `..`), created if missing; refused
/// if it is a symbolic link or not a folder (what the bench writes into its own outputs).
pub fn subdir(base: &Path, name: &str) -> Result<PathBuf, FileError> {
    let p = base.join(name);
    if name.is_empty() || name.contains('/') || name == ".." || name == "." {
        return Err(FileError::io(&p, io::Error::other("not one folder name")));
    }
    match fs::symlink_metadata(&p) {
        Ok(m) if m.file_type().is_symlink() => Err(FileError::Link { path: p }),
        Ok(m) if m.is_dir() => Ok(p),
        Ok(m) => Err(FileError::NotRegular {
            what: file_type_name(&m),
            kind: "folder",
            path: p,
        }),
        Err(_) => match fs::create_dir(&p) {
            Ok(()) => Ok(p),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => subdir(base, name),
            Err(e) => Err(FileError::io(&p, e)),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("hivc-fsio-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_fifo_a_device_and_a_folder_are_refused_without_blocking() {
        let d = tmp("fifo");
        let fifo = d.join("summary.json");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
        let e = read_text(&fifo, Kind::Summary).unwrap_err().to_string();
        assert!(e.contains("a FIFO, not a regular file"), "{e}");
        let e = read(Path::new("/dev/zero"), Kind::Eds)
            .unwrap_err()
            .to_string();
        assert!(e.contains("a device, not a regular file"), "{e}");
        let e = read(&d, Kind::Config).unwrap_err().to_string();
        assert!(e.contains("a folder"), "{e}");
    }

    #[test]
    fn a_file_over_its_cap_is_refused_and_a_link_is_refused_inside() {
        let d = tmp("cap");
        let big = d.join("big.txt");
        fs::write(&big, vec![b'a'; (Kind::System.cap_bytes() + 1) as usize]).unwrap();
        let e = read(&big, Kind::System).unwrap_err().to_string();
        assert!(e.contains("more than 65536 bytes"), "{e}");
        let link = d.join("link.csv");
        std::os::unix::fs::symlink(&big, &link).unwrap();
        assert!(matches!(
            read_text_inside(&link, Kind::RunLog),
            Err(FileError::Link { .. })
        ));
        assert_eq!(read(&link, Kind::Config).unwrap().len(), 65537);
    }

    #[test]
    fn an_atomic_write_replaces_a_planted_link_and_keeps_the_files_mode() {
        let d = tmp("write");
        let victim = d.join("victim");
        fs::write(&victim, "precious").unwrap();
        let target = d.join("report.md");
        std::os::unix::fs::symlink(&victim, &target).unwrap();
        // a planted temp-looking name does not matter either
        std::os::unix::fs::symlink(&victim, d.join(".report.md.tmp")).unwrap();
        write_atomic(&target, b"new").unwrap();
        assert_eq!(fs::read_to_string(&victim).unwrap(), "precious");
        assert_eq!(fs::read_to_string(&target).unwrap(), "new");
        assert!(
            !fs::symlink_metadata(&target)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        let bench = d.join("bench.toml");
        fs::write(&bench, "a = 1\n").unwrap();
        fs::set_permissions(&bench, fs::Permissions::from_mode(0o600)).unwrap();
        write_atomic(&bench, b"a = 2\n").unwrap();
        let mode = fs::metadata(&bench).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
    }

    #[test]
    fn a_new_file_is_never_created_through_a_planted_link() {
        let d = tmp("create-link");
        let victim = d.join("victim");
        fs::write(&victim, "precious").unwrap();
        std::os::unix::fs::symlink(&victim, d.join("log.csv")).unwrap();
        std::os::unix::fs::symlink(d.join("absent"), d.join("dangling.csv")).unwrap();
        assert!(create_new(&d.join("log.csv")).is_err());
        assert!(create_new(&d.join("dangling.csv")).is_err());
        assert!(
            !d.join("absent").exists(),
            "a dangling link's target is not made"
        );
        assert_eq!(fs::read_to_string(&victim).unwrap(), "precious");
    }

    #[test]
    fn a_subfolder_that_is_a_link_is_refused() {
        let d = tmp("subdir");
        let elsewhere = tmp("subdir-elsewhere");
        std::os::unix::fs::symlink(&elsewhere, d.join("plots")).unwrap();
        assert!(matches!(subdir(&d, "plots"), Err(FileError::Link { .. })));
        assert_eq!(subdir(&d, "trajectories").unwrap(), d.join("trajectories"));
        assert!(subdir(&d, "../x").is_err());
    }
}
