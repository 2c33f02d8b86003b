//! The output folder of a campaign: locked (`flock`) for the campaign, never shared with
//! another campaign, files created new and never through a symlink, JSON written atomically
//! (temp file + rename). A 1 MiB ballast file is set aside at the start: when the disk fills
//! during the campaign, it is given back so the final manifest can still be written.

use std::fs::{self, File};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};

/// What to do when `--out` already holds a campaign.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reuse {
    Refuse,
    /// Write the new campaign into a new subfolder of it.
    NewSubfolder,
}

/// An output folder that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum OutError {
    #[error("cannot create --out {}: {source}", path.display())]
    Create {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("--out {} is not writable (or the disk is full): {source}", path.display())]
    NotWritable {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("--out {} is in use by another campaign{}", path.display(), holder.map(|p| format!(" (pid {p})")).unwrap_or_default())]
    Locked { path: PathBuf, holder: Option<u32> },
    #[error("--out {} already holds a campaign ({state}); choose another folder, or pass --new-subfolder to write into a new subfolder of it", path.display())]
    HoldsCampaign { path: PathBuf, state: String },
}

const LOCK: &str = ".hivc-bench.lock";
const BALLAST: &str = ".hivc-bench.reserve";
/// Bytes set aside for the final manifest and summary.
pub const BALLAST_BYTES: usize = 1 << 20;

/// A locked output folder.
#[derive(Debug)]
pub struct OutDir {
    path: PathBuf,
    _lock: File,
    ballast: Option<PathBuf>,
    /// This campaign created the folder.
    created: bool,
}

/// Opens a file for writing that must not exist yet and is never a symlink.
pub use bench_config::fsio::create_new;

impl OutDir {
    /// Creates (if needed) and locks `path` for one campaign.
    pub fn open(path: &Path, reuse: Reuse) -> Result<Self, OutError> {
        let created = fs::symlink_metadata(path).is_err();
        bench_config::fsio::create_dirs(path).map_err(|e| OutError::Create {
            path: path.into(),
            source: io::Error::other(e.to_string()),
        })?;
        let lock = lock(path)?;
        if fs::symlink_metadata(path.join("manifest.json")).is_ok() {
            let state = describe_manifest(&path.join("manifest.json"));
            drop(lock);
            return match reuse {
                Reuse::Refuse => Err(OutError::HoldsCampaign {
                    path: path.into(),
                    state,
                }),
                Reuse::NewSubfolder => Self::open(&fresh_subfolder(path), Reuse::Refuse),
            };
        }
        let mut lock = lock;
        let _ = lock
            .set_len(0)
            .and_then(|_| writeln!(lock, "{}", std::process::id()));
        let ballast = path.join(BALLAST);
        let _ = fs::remove_file(&ballast);
        let dir = Self {
            path: path.into(),
            _lock: lock,
            ballast: Some(ballast.clone()),
            created,
        };
        match create_new(&ballast).and_then(|mut f| {
            f.write_all(&[0u8; BALLAST_BYTES])
                .and_then(|_| f.sync_all())
        }) {
            Ok(()) => Ok(dir),
            Err(source) => {
                dir.abandon();
                Err(OutError::NotWritable {
                    path: path.into(),
                    source,
                })
            }
        }
    }

    /// Gives the folder up before anything was written: ballast and lock file removed, and
    /// the folder itself if this campaign created it and it is empty.
    pub fn abandon(mut self) {
        self.release_ballast();
        let _ = fs::remove_file(self.path.join(LOCK));
        if self.created {
            let _ = fs::remove_dir(&self.path);
        }
    }

    /// Takes back what a failed command wrote: the files `names` (paths inside the folder),
    /// the subfolders they made when empty, the ballast and the lock, and the folder itself
    /// if this command created it and it is empty then.
    pub fn discard(self, names: &[&str]) {
        let mut dirs = std::collections::BTreeSet::new();
        for name in names.iter().filter(|n| stays_inside(n)) {
            let _ = fs::remove_file(self.path.join(name));
            let mut p = Path::new(name).parent();
            while let Some(d) = p.filter(|d| !d.as_os_str().is_empty()) {
                dirs.insert(d.to_path_buf());
                p = d.parent();
            }
        }
        // the deepest first
        for d in dirs.iter().rev() {
            let _ = fs::remove_dir(self.path.join(d));
        }
        self.abandon();
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Creates a new file `name` in the folder (never an existing one, never via a symlink).
    pub fn create(&self, name: &str) -> io::Result<File> {
        create_new(&self.path.join(name))
    }

    /// Writes `bytes` to `name` atomically: a new temp file, synced, renamed over `name` (a
    /// rename replaces a symlink, it does not follow it). On a full disk the ballast is given
    /// back and the write tried once more.
    pub fn write_atomic(&mut self, name: &str, bytes: &[u8]) -> io::Result<()> {
        match self.try_write_atomic(name, bytes) {
            Err(e) if e.raw_os_error() == Some(libc::ENOSPC) && self.ballast.is_some() => {
                self.release_ballast();
                self.try_write_atomic(name, bytes)
            }
            r => r,
        }
    }

    fn try_write_atomic(&self, name: &str, bytes: &[u8]) -> io::Result<()> {
        bench_config::fsio::write_atomic(&self.path.join(name), bytes).map_err(|e| e.into_io())
    }

    /// Gives the ballast back to the file system.
    pub fn release_ballast(&mut self) {
        if let Some(b) = self.ballast.take() {
            let _ = fs::remove_file(b);
        }
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        self.release_ballast();
    }
}

fn lock(path: &Path) -> Result<File, OutError> {
    let p = path.join(LOCK);
    let f = bench_config::fsio::open_lock(&p).map_err(|source| OutError::NotWritable {
        path: path.into(),
        source,
    })?;
    match f.try_lock() {
        Ok(()) => Ok(f),
        Err(_) => {
            let mut s = String::new();
            let _ = Read::take(&f, 64).read_to_string(&mut s);
            Err(OutError::Locked {
                path: path.into(),
                holder: s.trim().parse().ok(),
            })
        }
    }
}

/// A new subfolder `<UTC time>` (or `-2`, `-3`, … if taken) of `path`.
fn fresh_subfolder(path: &Path) -> PathBuf {
    fresh_folder(path, "")
}

/// `parent/<prefix><UTC time>` that does not exist yet (`-2`, `-3`, … appended as needed).
pub fn fresh_folder(parent: &Path, prefix: &str) -> PathBuf {
    let base = format!(
        "{prefix}{}",
        crate::output::stamp::utc_now().replace(':', "")
    );
    (1..)
        .map(|n| {
            if n == 1 {
                parent.join(&base)
            } else {
                parent.join(format!("{base}-{n}"))
            }
        })
        .find(|p| fs::symlink_metadata(p).is_err())
        .unwrap_or_else(|| parent.join(base))
}

/// A folder for a command's outputs that is new or empty (nothing in it is overwritten): a
/// file, a link or a folder with anything in it is refused.
pub fn new_or_empty(out: &Path) -> io::Result<()> {
    let Ok(meta) = fs::symlink_metadata(out) else {
        return Ok(());
    };
    let refuse = |why: &str| {
        Err(io::Error::new(
            io::ErrorKind::AlreadyExists,
            why.to_string(),
        ))
    };
    if !meta.is_dir() {
        return refuse("a file, not a folder (or a link to one); choose a new folder");
    }
    if fs::read_dir(out)
        .map(|mut d| d.next().is_some())
        .unwrap_or(true)
    {
        return refuse("the folder is not empty; choose a new one");
    }
    Ok(())
}

/// What the manifest at `p` says of its campaign, and whether a `running` one is stale.
pub fn describe_manifest(p: &Path) -> String {
    let Ok(text) = bench_config::fsio::read_text(p, bench_config::fsio::Kind::Summary) else {
        return "a manifest.json that cannot be read".into();
    };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
        return "a manifest.json that is not valid JSON".into();
    };
    let outcome = v["outcome"].as_str().unwrap_or("unknown");
    if outcome != "running" {
        return format!(
            "{outcome}, profile {}",
            v["profile"].as_str().unwrap_or("?")
        );
    }
    let pid = v["pid"].as_u64().unwrap_or(0) as i32;
    let host = v["host"].as_str().unwrap_or("?");
    if host == crate::output::stamp::hostname() && pid > 0 && !pid_alive(pid) {
        format!("stale: it says running under pid {pid}, which is gone: that campaign was killed")
    } else {
        format!("running under pid {pid} on {host}")
    }
}

fn pid_alive(pid: i32) -> bool {
    // SAFETY: kill with signal 0 only checks for the process.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// Free bytes on the file system that holds `path` (or the nearest folder above it that
/// exists).
pub fn free_bytes(path: &Path) -> Option<u64> {
    let mut p = path;
    while !(p.as_os_str().is_empty() || p.exists()) {
        p = p.parent()?;
    }
    let p = if p.as_os_str().is_empty() {
        Path::new(".")
    } else {
        p
    };
    let c = std::ffi::CString::new(p.as_os_str().as_encoded_bytes()).ok()?;
    // SAFETY: c is a valid NUL-terminated path, st a valid out-pointer.
    unsafe {
        let mut st: libc::statvfs = std::mem::zeroed();
        (libc::statvfs(c.as_ptr(), &mut st) == 0).then(|| st.f_bavail as u64 * st.f_frsize as u64)
    }
}

/// The default output folder of a campaign: `runs/<profile>-<UTC time>[-shard-I-of-N]`, with
/// `-2`, `-3`, … when that exists.
pub fn default_path(plan: &crate::plan::profile::RunPlan) -> PathBuf {
    let shard = plan.shard.map_or(String::new(), |s| {
        format!("-shard-{}-of-{}", s.index, s.count)
    });
    let base = format!(
        "runs/{}-{}{shard}",
        plan.name,
        crate::output::stamp::utc_now().replace(':', "")
    );
    (1..)
        .map(|n| {
            if n == 1 {
                PathBuf::from(&base)
            } else {
                PathBuf::from(format!("{base}-{n}"))
            }
        })
        .find(|p| !p.exists())
        .unwrap_or_else(|| PathBuf::from(base))
}

/// A campaign that would not fit the free disk.
#[derive(Debug, thiserror::Error)]
#[error("the campaign needs about {} on disk (its CSVs about {}, the 1 MiB reserve for the final manifest and the inputs' copies), but {} has only {} free", crate::plan::budget::human_bytes(*.need), crate::plan::budget::human_bytes(*.csv), .path.display(), crate::plan::budget::human_bytes(*.free))]
pub struct NoSpace {
    pub need: u64,
    pub csv: u64,
    pub free: u64,
    pub path: PathBuf,
}

/// `--out` as `check` and `run` both judge it before anything is written.
#[derive(Debug, thiserror::Error)]
pub enum PreflightError {
    #[error(transparent)]
    Out(#[from] OutError),
    #[error(transparent)]
    NoSpace(#[from] NoSpace),
    #[error("--out {}: {} is not a folder", out.display(), at.display())]
    NotAFolder { out: PathBuf, at: PathBuf },
    #[error("--out {} is a symbolic link; give the folder it points to", out.display())]
    Link { out: PathBuf },
    #[error("--out {} already has {name}, which the campaign would write; choose another folder, or pass --new-subfolder", out.display())]
    Taken { out: PathBuf, name: String },
}

/// What the disk must hold for a campaign, and has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DiskPlan {
    /// The CSVs' expected size (the average row, a quarter added).
    pub csv_expected: u64,
    /// Their upper bound (every run at its longest, every row its widest).
    pub csv_max: u64,
    /// What is refused when it is more than `free`: expected CSVs, reserve, copies.
    pub need: u64,
    pub free: Option<u64>,
}

/// The one preflight of `--out` that `check` and `run` share: the folder can be made there
/// (no file on the way, the folder itself not a link, the nearest folder writable), it holds
/// no campaign unless a new subfolder is asked for, and the disk holds the expected CSVs, the
/// 1 MiB reserve and `copies_bytes` of input copies.
pub fn preflight(
    out: &Path,
    reuse: Reuse,
    plan: &crate::plan::profile::RunPlan,
    csv: crate::output::runlog::CsvOptions,
    candump: bool,
    copies_bytes: u64,
) -> Result<DiskPlan, PreflightError> {
    let existing = nearest_existing(out)?;
    if existing == out && reuse == Reuse::Refuse {
        if fs::symlink_metadata(out.join("manifest.json")).is_ok() {
            return Err(OutError::HoldsCampaign {
                state: describe_manifest(&out.join("manifest.json")),
                path: out.into(),
            }
            .into());
        }
        if let Some(name) =
            campaign_files(plan, csv, candump).find(|n| fs::symlink_metadata(out.join(n)).is_ok())
        {
            return Err(PreflightError::Taken {
                out: out.into(),
                name,
            });
        }
    }
    let writable = std::ffi::CString::new(existing.as_os_str().as_encoded_bytes())
        .ok()
        // SAFETY: a valid NUL-terminated path; access(2) only reads it.
        .is_some_and(|c| unsafe { libc::access(c.as_ptr(), libc::W_OK | libc::X_OK) } == 0);
    if !writable {
        return Err(OutError::NotWritable {
            path: out.into(),
            source: io::Error::from(io::ErrorKind::PermissionDenied),
        }
        .into());
    }
    let csv_expected = csv.planned_bytes(plan.budget.csv_bytes).saturating_mul(5) / 4;
    let plan = DiskPlan {
        csv_expected,
        csv_max: csv.max_bytes(&plan.budget),
        need: csv_expected
            .saturating_add(BALLAST_BYTES as u64)
            .saturating_add(copies_bytes),
        free: free_bytes(out),
    };
    match plan.free {
        Some(free) if plan.need > free => Err(NoSpace {
            need: plan.need,
            csv: csv_expected,
            free,
            path: out.into(),
        }
        .into()),
        _ => Ok(plan),
    }
}

/// The files a campaign writes into its folder (besides `inputs/` and `plots/`).
fn campaign_files(
    plan: &crate::plan::profile::RunPlan,
    csv: crate::output::runlog::CsvOptions,
    candump: bool,
) -> impl Iterator<Item = String> + '_ {
    let fixed = [
        "summary.json",
        "results.csv",
        "frequency_response.csv",
        "report.md",
        "report.html",
    ];
    let logs = plan
        .runs
        .iter()
        .filter(move |_| candump)
        .map(crate::output::runlog::candump_name);
    fixed
        .into_iter()
        .map(str::to_string)
        .chain(
            plan.runs
                .iter()
                .filter_map(move |r| csv.file_name(&crate::output::runlog::stem(r))),
        )
        .chain(logs)
}

/// `out` itself if it is there (a folder, not a link), else the nearest folder above it that
/// is, with no file on the way.
fn nearest_existing(out: &Path) -> Result<PathBuf, PreflightError> {
    if fs::symlink_metadata(out).is_ok_and(|m| m.file_type().is_symlink()) {
        return Err(PreflightError::Link { out: out.into() });
    }
    for p in out.ancestors().filter(|p| !p.as_os_str().is_empty()) {
        match fs::metadata(p) {
            Ok(m) if m.is_dir() => return Ok(p.into()),
            Ok(_) => {
                return Err(PreflightError::NotAFolder {
                    out: out.into(),
                    at: p.into(),
                });
            }
            Err(_) => {}
        }
    }
    Ok(PathBuf::from("."))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let p = std::env::temp_dir().join(format!("hivc-out-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&p);
        p
    }

    #[test]
    fn a_folder_is_locked_and_a_used_one_refused() {
        let p = tmp("lock");
        let mut a = OutDir::open(&p, Reuse::Refuse).unwrap();
        let e = OutDir::open(&p, Reuse::Refuse).unwrap_err();
        assert!(
            matches!(e, OutError::Locked { holder: Some(pid), .. } if pid == std::process::id()),
            "{e}"
        );
        a.write_atomic(
            "manifest.json",
            b"{\"outcome\": \"completed\", \"profile\": \"x\"}",
        )
        .unwrap();
        drop(a);
        let e = OutDir::open(&p, Reuse::Refuse).unwrap_err().to_string();
        assert!(
            e.contains("already holds a campaign (completed, profile x)"),
            "{e}"
        );
        let b = OutDir::open(&p, Reuse::NewSubfolder).unwrap();
        assert_eq!(b.path().parent(), Some(p.as_path()));
    }

    #[test]
    fn files_are_never_written_through_a_symlink() {
        let p = tmp("link");
        let mut d = OutDir::open(&p, Reuse::Refuse).unwrap();
        let target = p.with_extension("target");
        fs::write(&target, "precious").unwrap();
        std::os::unix::fs::symlink(&target, p.join("run-000-x.csv")).unwrap();
        assert!(
            d.create("run-000-x.csv").is_err(),
            "create refuses a planted symlink"
        );
        std::os::unix::fs::symlink(&target, p.join("manifest.json")).unwrap();
        d.write_atomic("manifest.json", b"{}").unwrap();
        assert_eq!(fs::read_to_string(&target).unwrap(), "precious");
        assert!(
            !fs::symlink_metadata(p.join("manifest.json"))
                .unwrap()
                .file_type()
                .is_symlink()
        );
    }

    #[test]
    fn a_stale_running_manifest_is_called_stale() {
        let p = tmp("stale");
        fs::create_dir_all(&p).unwrap();
        let m = format!(
            "{{\"outcome\": \"running\", \"pid\": 999999999, \"host\": \"{}\"}}",
            crate::output::stamp::hostname()
        );
        fs::write(p.join("manifest.json"), m).unwrap();
        let e = OutDir::open(&p, Reuse::Refuse).unwrap_err().to_string();
        assert!(
            e.contains("stale: it says running under pid 999999999, which is gone"),
            "{e}"
        );
    }
}

/// Whether `name` (read from a campaign's own JSON) stays inside the folder it is joined to:
/// relative, no `..`, no root. A summary or manifest edited to point elsewhere is refused.
pub fn stays_inside(name: &str) -> bool {
    let p = std::path::Path::new(name);
    !name.is_empty()
        && p.components()
            .all(|c| matches!(c, std::path::Component::Normal(_)))
}

#[cfg(test)]
mod inside_tests {
    #[test]
    fn only_plain_relative_names_stay_inside() {
        for ok in [
            "run-000-x.csv",
            "inputs/bench.toml",
            "inputs/trajectories/1-t.csv",
        ] {
            assert!(super::stays_inside(ok), "{ok}");
        }
        for bad in ["", "../x.csv", "/etc/passwd", "inputs/../../x", "./x"] {
            assert!(!super::stays_inside(bad), "{bad}");
        }
    }
}
