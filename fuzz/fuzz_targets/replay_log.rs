//! Hostile CAN logs for `replay` (issue #24): a small campaign is played once with
//! `--candump` (in-process emulator, lock-step); each case damages one of its logs as a cut
//! file, a flaky disk or a hostile user would (cut at a byte, bytes flipped, lines left out,
//! repeated, swapped or replaced by arbitrary text, IDs and data edited, the whole file
//! arbitrary bytes) and replays it. It must not panic or hang (libFuzzer's -timeout); a replay
//! that says ok has written replay.json with a valid comparison, a refused one nothing.
#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

use clap::Parser;
use hivc_bench::cli::args::Cli;
use hivc_bench::cli::dispatch::dispatch;
use libfuzzer_sys::arbitrary::{Result, Unstructured};
use libfuzzer_sys::fuzz_target;

const PROFILE: &str = r#"name = "fuzz-replay"
[defaults]
settle_s = 0.05
[[runs]]
disturbance = { type = "sine", amplitude_mm = 1.0, frequency_hz = 4.0, cycles = 1 }
mode = "compound"
"#;

/// The campaign folder and its run's log, played once per process.
fn template() -> &'static (PathBuf, Vec<u8>) {
    static T: OnceLock<(PathBuf, Vec<u8>)> = OnceLock::new();
    T.get_or_init(|| {
        let root = std::env::temp_dir().join(format!("hivc-fuzz-replay-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).expect("root");
        let profile = root.join("p.toml");
        std::fs::write(&profile, PROFILE).expect("profile");
        let out = root.join("campaign");
        let args = ["hivc-bench", "run", profile.to_str().expect("path"), "--out"];
        let mut args: Vec<&str> = args.to_vec();
        args.extend([out.to_str().expect("path"), "--candump", "--jobs", "1"]);
        dispatch(Cli::parse_from(args).cmd).expect("the campaign runs");
        let log = std::fs::read_dir(&out)
            .expect("campaign")
            .flatten()
            .map(|e| e.path())
            .find(|p| p.to_string_lossy().ends_with(".candump.log"))
            .expect("a CAN log");
        let bytes = std::fs::read(log).expect("log");
        (out, bytes)
    })
}

/// One damage to the log's lines.
fn damage(lines: &mut Vec<Vec<u8>>, u: &mut Unstructured) -> Result<()> {
    if lines.is_empty() {
        return Ok(());
    }
    let i = u.choose_index(lines.len())?;
    let n = u.int_in_range(1..=200usize)?.min(lines.len() - i);
    match u.int_in_range(0..=7u8)? {
        0 => {
            lines.drain(i..i + n);
        }
        1 => {
            let copy: Vec<Vec<u8>> = lines[i..i + n].to_vec();
            lines.splice(i..i, copy);
        }
        2 => {
            let j = u.choose_index(lines.len())?;
            lines.swap(i, j);
        }
        3 => lines[i] = u.arbitrary::<Vec<u8>>()?,
        4 => {
            // a byte of the line flipped
            let l = &mut lines[i];
            if !l.is_empty() {
                let k = u.choose_index(l.len())?;
                l[k] ^= u.arbitrary::<u8>()? | 1;
            }
        }
        5 => {
            // the line's ID or data replaced by other hex
            let text = String::from_utf8_lossy(&lines[i]).to_string();
            let hex: String = (0..u.int_in_range(0..=20usize)?)
                .map(|_| Ok(b"0123456789ABCDEF#"[u.choose_index(17)?] as char))
                .collect::<Result<_>>()?;
            if let Some(k) = text.rfind(' ') {
                lines[i] = format!("{} {hex}", &text[..k]).into_bytes();
            }
        }
        6 => lines.truncate(i),
        _ => lines.insert(i, u.arbitrary::<Vec<u8>>()?),
    }
    Ok(())
}

static CASE: AtomicU64 = AtomicU64::new(0);

fuzz_target!(|data: &[u8]| {
    let (campaign, log) = template();
    let mut u = Unstructured::new(data);
    let bytes = if u.ratio(1, 16).unwrap_or(false) {
        u.arbitrary::<Vec<u8>>().unwrap_or_default()
    } else {
        let mut lines: Vec<Vec<u8>> = log.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect();
        for _ in 0..u.int_in_range(1..=4u8).unwrap_or(1) {
            if damage(&mut lines, &mut u).is_err() {
                break;
            }
        }
        let mut b = lines.join(&b'\n');
        if u.ratio(1, 4).unwrap_or(false) {
            let cut = u.int_in_range(0..=b.len()).unwrap_or(b.len());
            b.truncate(cut);
        }
        b
    };
    let case = campaign.with_file_name(format!("case-{}", CASE.fetch_add(1, Ordering::Relaxed)));
    let _ = std::fs::remove_dir_all(&case);
    std::fs::create_dir_all(&case).expect("case");
    let damaged = case.join("damaged.candump.log");
    std::fs::write(&damaged, &bytes).expect("damaged log");
    let out = case.join("out");
    let args = vec![
        "hivc-bench".to_string(),
        "replay".into(),
        damaged.display().to_string(),
        "--campaign".into(),
        campaign.display().to_string(),
        "--run".into(),
        "1".into(),
        "--out".into(),
        out.display().to_string(),
    ];
    match dispatch(Cli::parse_from(args).cmd) {
        Ok(()) => {
            let text = std::fs::read_to_string(out.join("replay.json")).expect("replay.json");
            let v: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
            assert!(v["comparison"]["cycles_recorded"].is_u64(), "{v}");
        }
        Err(e) => assert!(!out.exists(), "a refused replay writes nothing: {e}"),
    }
    let _ = std::fs::remove_dir_all(&case);
});
