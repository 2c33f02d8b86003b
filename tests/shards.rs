//! `--shard I/N` and `merge` (issue #13): three shards of a campaign, merged, equal the
//! unsharded campaign bit for bit (CSVs; the summary but for measured compute times); bad
//! merges are refused with a clear error and leave nothing behind.

use crate::common::*;

const PROFILE: &str = r#"name = "shards"
seed = 5
[defaults]
force_setpoint_n = 0.0
settle_s = 0.2

[[matrix]]
disturbance = "sine"
amplitude_mm = [1.0, 2.0]
frequency_hz = [1.0, 2.0]
cycles = 2
mode = ["none", "gcf1", "own_motion_ff"]
plant_variations = [{ "fluid.beta_e_pa" = 0.8 }]

[[matrix]]
disturbance = "step"
amplitude_mm = [1.0, 4.0]
at_s = 0.2
hold_s = 0.3
mode = ["none", "compound"]
"#;

#[test]
fn three_shards_merged_equal_the_whole_campaign() {
    let (o, whole) = run_profile("sh-whole", PROFILE, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut parts = Vec::new();
    let mut counts = Vec::new();
    for i in 1..=3 {
        let (o, d) = run_profile(&format!("sh-{i}"), PROFILE, &["--shard", &format!("{i}/3")]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        counts.push(file_names(&d, ".csv").len());
        parts.push(d);
    }
    // 8 sine conditions (4 cells, nominal and beta_e x 0.8) of 3 modes, 2 steps of 2 modes
    assert_eq!(counts.iter().sum::<usize>(), 28);
    assert!(counts.iter().all(|&c| c > 0), "{counts:?}");
    let merged = tmp("sh-merged");
    let _ = std::fs::remove_dir_all(&merged);
    let mut args = vec!["merge", "--out", merged.to_str().unwrap()];
    // shards in any order
    for d in parts.iter().rev() {
        args.push(d.to_str().unwrap());
    }
    let o = hivc(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("merged 3 shards"));
    assert_eq!(file_names(&whole, ".csv"), file_names(&merged, ".csv"));
    for n in file_names(&whole, ".csv") {
        assert!(
            std::fs::read(whole.join(&n)).unwrap() == std::fs::read(merged.join(&n)).unwrap(),
            "{n}"
        );
    }
    assert_eq!(
        summary_untimed(json(&whole.join("summary.json"))),
        summary_untimed(json(&merged.join("summary.json")))
    );
    // the frequency response of the whole campaign, from the shards' runs
    let response = std::fs::read_to_string(whole.join("frequency_response.csv")).unwrap();
    assert_eq!(response.lines().count(), 1 + 8 * 3, "{response}");
    assert_eq!(
        response,
        std::fs::read_to_string(merged.join("frequency_response.csv")).unwrap()
    );
    // results.csv of the merge is the whole campaign's, but for the host's clock
    let untimed = |dir: &std::path::Path| -> Vec<Vec<String>> {
        let mut r = csv::Reader::from_path(dir.join("results.csv")).unwrap();
        let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
        r.records()
            .map(|row| {
                let row = row.unwrap();
                header
                    .iter()
                    .zip(row.iter())
                    .filter(|(h, _)| !h.ends_with("_us"))
                    .map(|(_, v)| v.to_string())
                    .collect()
            })
            .collect()
    };
    assert_eq!(untimed(&whole), untimed(&merged));
    assert_eq!(
        untimed(&whole).len(),
        json(&whole.join("summary.json"))["runs"]
            .as_array()
            .unwrap()
            .len()
    );
    // the merged folder keeps the inputs its manifest lists
    for f in [
        "inputs/profile.toml",
        "inputs/bench.toml",
        "inputs/plant.toml",
    ] {
        assert_eq!(
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(merged.join(f)).unwrap(),
            "{f}"
        );
    }
    let (mw, mm) = (
        json(&whole.join("manifest.json")),
        json(&merged.join("manifest.json")),
    );
    let runs = |m: &serde_json::Value| -> Vec<(u64, String)> {
        m["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                (
                    r["index"].as_u64().unwrap(),
                    r["csv"].as_str().unwrap().to_string(),
                )
            })
            .collect()
    };
    assert_eq!(runs(&mw), runs(&mm));
    assert_eq!(mm["outcome"], "completed");
    assert_eq!(mm["budget"]["runs"], mw["budget"]["runs"]);
    assert_eq!(mm["budget"]["cycles"], mw["budget"]["cycles"]);
    assert_eq!(mm["merged_from"].as_array().unwrap().len(), 3);

    // refused: a missing shard, a shard twice, a folder that is not a shard, a used --out
    let bad_out = tmp("sh-bad");
    for (dirs, want) in [
        (vec![&parts[0], &parts[1]], "shards missing: [3] of 3"),
        (vec![&parts[0], &parts[1], &parts[1]], "is given twice"),
        (vec![&parts[0], &parts[1], &whole], "is not a shard"),
    ] {
        let _ = std::fs::remove_dir_all(&bad_out);
        let mut a = vec!["merge", "--out", bad_out.to_str().unwrap()];
        a.extend(dirs.iter().map(|d| d.to_str().unwrap()));
        let o = hivc(&a);
        assert_eq!(o.status.code(), Some(2), "{want}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(want),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(!bad_out.exists(), "{want}: nothing written");
    }
    let o = hivc(&[
        "merge",
        "--out",
        merged.to_str().unwrap(),
        parts[0].to_str().unwrap(),
        parts[1].to_str().unwrap(),
        parts[2].to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "a merged folder is not merged into again"
    );
}

#[test]
fn bad_shard_arguments_are_refused() {
    for bad in ["0/3", "4/3", "1/0", "x", "1-3", "2/"] {
        let (o, dir) = run_profile(
            &format!("sh-arg-{}", bad.replace('/', "_")),
            PROFILE,
            &["--shard", bad],
        );
        assert_eq!(o.status.code(), Some(2), "{bad}");
        assert!(!dir.exists());
    }
}

const SMALL: &str = r#"name = "shards-small"
seed = 3
[defaults]
settle_s = 0.1
[[matrix]]
disturbance = "step"
amplitude_mm = [1.0, 2.0]
at_s = 0.1
hold_s = 0.1
mode = ["none", "gcf1"]
"#;

/// A copy of a shard folder (`cp -a`) with its JSON files edited.
fn edited_copy(
    from: &std::path::Path,
    name: &str,
    edit: impl Fn(&mut serde_json::Value, &mut serde_json::Value),
) -> std::path::PathBuf {
    let to = tmp(name);
    let _ = std::fs::remove_dir_all(&to);
    assert!(
        std::process::Command::new("cp")
            .args(["-a"])
            .arg(from)
            .arg(&to)
            .status()
            .unwrap()
            .success()
    );
    let (mut m, mut s) = (
        json(&to.join("manifest.json")),
        json(&to.join("summary.json")),
    );
    edit(&mut m, &mut s);
    std::fs::write(to.join("manifest.json"), m.to_string()).unwrap();
    std::fs::write(to.join("summary.json"), s.to_string()).unwrap();
    to
}

/// An empty shard is refused by `check` and `run` with the number of conditions; merge checks
/// every shard's manifest, build, shard plan and runs before it writes, and a refusal leaves no
/// folder (issue #21: a shard claiming another index, two versions, a run twice, a summary that
/// is not its manifest's, a missing run, a FIFO log, and a disk out of inodes mid-copy).
#[test]
fn merge_checks_everything_before_it_writes() {
    for cmd in ["check", "run"] {
        let prof = tmp("sm-empty.toml");
        std::fs::write(&prof, SMALL).unwrap();
        let out = tmp("sm-empty");
        let o = hivc(&[
            cmd,
            prof.to_str().unwrap(),
            "--shard",
            "3/3",
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {err}");
        assert!(
            err.contains("--shard 3/3: the campaign has only 2 condition(s)"),
            "{err}"
        );
        assert!(err.contains("use at most 2 shards"), "{err}");
        assert!(!out.exists());
    }
    let (o1, s1) = run_profile("sm-1", SMALL, &["--shard", "1/2"]);
    let (o2, s2) = run_profile("sm-2", SMALL, &["--shard", "2/2"]);
    assert!(o1.status.success() && o2.status.success());
    let m1 = json(&s1.join("manifest.json"));
    assert_eq!(m1["shard"]["conditions"], 2);
    assert_eq!(m1["shard"]["campaign_runs"], 4);
    // runs 0, 1 are condition 0 (none, gcf1 of 1 mm), runs 2, 3 condition 1
    let conds: Vec<_> = m1["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (r["index"].as_u64(), r["condition"].as_u64()))
        .collect();
    assert_eq!(conds, [(Some(1), Some(1)), (Some(2), Some(1))]);

    let relabelled = edited_copy(&s1, "sm-relabel", |m, _| m["shard"]["index"] = 2.into());
    let version = edited_copy(&s2, "sm-version", |m, _| m["version"] = "0.0.1".into());
    let commit = edited_copy(&s2, "sm-commit", |m, _| m["git_commit"] = "0000000".into());
    let twice = edited_copy(&s2, "sm-twice", |m, s| {
        m["runs"][0]["index"] = 1.into();
        s["runs"][0]["index"] = 1.into();
    });
    let summary = edited_copy(&s2, "sm-summary", |_, s| s["runs"][1]["index"] = 7.into());
    let missing = edited_copy(&s2, "sm-missing", |m, s| {
        m["runs"].as_array_mut().unwrap().pop();
        s["runs"].as_array_mut().unwrap().pop();
    });
    let csv_twice = edited_copy(&s2, "sm-csv-twice", |m, _| {
        m["runs"][0]["csv"] = "run-001-step-1mm-none.csv".into();
    });
    let json_log = edited_copy(&s2, "sm-json-log", |m, s| {
        m["runs"][0]["csv"] = "manifest.json".into();
        s["runs"][0]["csv"] = "manifest.json".into();
    });
    let sub_log = edited_copy(&s2, "sm-sub-log", |m, s| {
        m["runs"][0]["csv"] = "sub/x.csv".into();
        s["runs"][0]["csv"] = "sub/x.csv".into();
    });
    let fifo = edited_copy(&s2, "sm-fifo", |_, _| ());
    let log = csvs(&fifo)[0].clone();
    std::fs::remove_file(&log).unwrap();
    assert!(
        std::process::Command::new("mkfifo")
            .arg(&log)
            .status()
            .unwrap()
            .success()
    );
    let bad_out = tmp("sm-bad");
    for (second, want) in [
        (
            &relabelled,
            "run 1 is of condition 1, which shard 2/2 does not hold",
        ),
        (&version, "is of another campaign: its version is \"0.0.1\""),
        (&commit, "its git_commit is \"0000000\""),
        (&twice, "run 1 is also in"),
        (
            &summary,
            "its summary.json lists runs 3 (\"run-003-step-2mm-none.csv\"), 7 (\"run-004-step-2mm-gcf1.csv\"), its manifest.json 3 (\"run-003-step-2mm-none.csv\"), 4 (\"run-004-step-2mm-gcf1.csv\")",
        ),
        (&missing, "runs missing from completed shards: [4] of 4"),
        (&fifo, "not a regular file"),
        (
            &csv_twice,
            "its summary.json lists runs 3 (\"run-003-step-2mm-none.csv\")",
        ),
        (
            &json_log,
            "run 3's log `manifest.json` is not a run log's name",
        ),
        (&sub_log, "run 3's log `sub/x.csv` is not a run log's name"),
    ] {
        let o = hivc(&[
            "merge",
            "--out",
            bad_out.to_str().unwrap(),
            s1.to_str().unwrap(),
            second.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{want}: {err}");
        assert!(err.contains(want), "{want}: {err}");
        assert!(!bad_out.exists(), "{want}: a refusal leaves no folder");
    }
    // a folder that holds a file the merge would write: refused before anything, the file kept
    std::fs::create_dir_all(&bad_out).unwrap();
    let mine = bad_out.join("run-003-step-2mm-none.csv");
    std::fs::write(&mine, "mine\n").unwrap();
    let o = hivc(&[
        "merge",
        "--out",
        bad_out.to_str().unwrap(),
        s1.to_str().unwrap(),
        s2.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("run-003-step-2mm-none.csv is there already")
    );
    assert_eq!(std::fs::read_to_string(&mine).unwrap(), "mine\n");
    assert_eq!(
        std::fs::read_dir(&bad_out).unwrap().count(),
        1,
        "nothing written beside it"
    );
    // a disk with room for the bytes but few inodes: the copy fails mid-way and what was
    // written is taken back (root mounts a tmpfs; without it the test says so)
    let mnt = tmp("sm-tmpfs");
    std::fs::create_dir_all(&mnt).unwrap();
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=50m,nr_inodes=7", "tmpfs"])
        .arg(&mnt)
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        println!("NOT RUN: cannot mount a tmpfs here (needs root)");
        return;
    }
    let out = mnt.join("merged");
    let o = hivc(&[
        "merge",
        "--out",
        out.to_str().unwrap(),
        s1.to_str().unwrap(),
        s2.to_str().unwrap(),
    ]);
    let left = std::fs::read_dir(&mnt).unwrap().count();
    let _ = std::process::Command::new("umount").arg(&mnt).status();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert_eq!(left, 0, "the failed merge took back what it wrote");
}
