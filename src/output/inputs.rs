//! The campaign's inputs kept in its folder: the profile, bench and plant as they were read
//! and validated, and every CSV trajectory, in `inputs/` with their SHA-256, so that a
//! campaign can be read (and run again) without the files it came from.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use super::manifest::InputCopy;
use crate::plan::disturbance::{self, Disturbance};
use crate::plan::inputs::Prepared;

/// Inputs that cannot be kept.
#[derive(Debug, thiserror::Error)]
pub enum KeepError {
    /// The folder already has an `inputs/`: not ours to touch.
    #[error(
        "{} already exists (a campaign that never started, or files of yours): move it away or choose another --out",
        .0.display()
    )]
    Exists(PathBuf),
    #[error("cannot create {}: {source}", path.display())]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// What goes into `inputs/`: role, source, bytes, the copy's name in the folder.
type Kept = (&'static str, PathBuf, Vec<u8>, PathBuf);

/// The files to keep: the three texts as read, then each CSV trajectory once.
fn files(profile: &Path, p: &Prepared) -> Vec<Kept> {
    let t = &p.texts;
    let mut files: Vec<Kept> = vec![
        (
            "profile",
            profile.to_path_buf(),
            t.profile.clone().into_bytes(),
            "inputs/profile.toml".into(),
        ),
        (
            "bench",
            t.bench.1.clone(),
            t.bench.0.clone().into_bytes(),
            "inputs/bench.toml".into(),
        ),
        (
            "plant",
            t.plant.1.clone(),
            t.plant.0.clone().into_bytes(),
            "inputs/plant.toml".into(),
        ),
    ];
    let dir = profile.parent().unwrap_or(Path::new("."));
    let mut seen = BTreeSet::new();
    for r in &p.plan.runs {
        if let Disturbance::Csv { file } = &r.disturbance {
            let src = disturbance::resolve(dir, file);
            if seen.insert(src.clone()) {
                // read (and validated) by the plan already; unreadable now: an empty copy,
                // its digest says so
                let bytes = bench_config::fsio::read(&src, bench_config::fsio::Kind::Trajectory)
                    .unwrap_or_default();
                let copy = PathBuf::from(format!(
                    "inputs/trajectories/{}-{}",
                    seen.len(),
                    src.file_name()
                        .map_or("x.csv".into(), |n| n.to_string_lossy())
                ));
                files.push(("trajectory", src, bytes, copy));
            }
        }
    }
    files
}

/// The campaign folder `dir`'s copy of its input `role` (profile, bench, plant) as its
/// manifest names it; none where it names none or a path that leaves the folder.
pub fn kept_copy(
    manifest: &serde_json::Value,
    dir: &Path,
    role: &str,
) -> Option<std::path::PathBuf> {
    manifest["inputs"]
        .as_array()?
        .iter()
        .find(|i| i["role"] == role)?["copy"]
        .as_str()
        .filter(|c| crate::output::outdir::stays_inside(c))
        .map(|c| dir.join(c))
}

/// Copies the inputs of `p` (read from `profile`) into `out/inputs/`.
pub fn keep(profile: &Path, p: &Prepared, out: &Path) -> Result<Vec<InputCopy>, KeepError> {
    let dir = out.join("inputs");
    if std::fs::symlink_metadata(&dir).is_ok() {
        return Err(KeepError::Exists(dir));
    }
    bench_config::fsio::subdir(out, "inputs")
        .and_then(|d| bench_config::fsio::subdir(&d, "trajectories"))
        .map_err(|e| KeepError::Create {
            path: dir.clone(),
            source: std::io::Error::other(e.to_string()),
        })?;
    let mut kept = Vec::new();
    for (role, source, bytes, copy) in files(profile, p) {
        let path = out.join(&copy);
        bench_config::fsio::create_new(&path)
            .and_then(|mut f| std::io::Write::write_all(&mut f, &bytes))
            .map_err(|source| KeepError::Write {
                path: path.clone(),
                source,
            })?;
        let sha256 = Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        kept.push(InputCopy {
            role,
            source,
            copy,
            sha256,
        });
    }
    Ok(kept)
}
