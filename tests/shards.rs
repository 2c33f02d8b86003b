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
