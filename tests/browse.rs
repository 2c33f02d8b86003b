//! `ls` and `show`: past campaigns read from their own files; a folder that is not a
//! campaign, a link and an edited manifest with terminal escapes are handled, nothing is
//! written.

use crate::common::*;

const PROFILE: &str = r#"name = "browse"
description = "two modes at 1 Hz"
[[matrix]]
disturbance = "sine"
amplitude_mm = [1.0]
frequency_hz = [1.0]
cycles = 2
mode = ["none", "gcf1"]
"#;

#[test]
fn ls_lists_campaigns_and_show_gives_one_at_a_glance() {
    let parent = tmp("browse-runs");
    let _ = std::fs::remove_dir_all(&parent);
    std::fs::create_dir_all(&parent).unwrap();
    let (o, first) = run_profile("browse-a", PROFILE, &["--note", "first try"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::rename(&first, parent.join("first")).unwrap();
    let (o, second) = run_profile("browse-b", PROFILE, &[]);
    assert!(o.status.success());
    // the second one edited: aborted, with an escape sequence in its reason
    let manifest = second.join("manifest.json");
    let mut m = json(&manifest);
    m["outcome"] = "aborted".into();
    m["reason_text"] = "tripped \u{1b}[2Jby \u{202e}hand".into();
    std::fs::write(&manifest, serde_json::to_string(&m).unwrap()).unwrap();
    std::fs::rename(&second, parent.join("second")).unwrap();
    std::fs::create_dir_all(parent.join("not-a-campaign")).unwrap();
    std::os::unix::fs::symlink(parent.join("first"), parent.join("link")).unwrap();
    let before = file_names(&parent.join("first"), "");
    let o = hivc(&["ls", parent.to_str().unwrap()]);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    let lines: Vec<&str> = out.lines().collect();
    assert!(lines[0].starts_with("started (UTC)"), "{out}");
    let first_line = lines.iter().position(|l| l.contains(" first ")).unwrap();
    let second_line = lines.iter().position(|l| l.contains(" second ")).unwrap();
    assert!(first_line < second_line, "oldest first: {out}");
    assert!(lines[first_line].contains("browse") && lines[first_line].contains("completed"));
    // runs 2, valid 2
    let counts: Vec<&str> = lines[first_line].split_whitespace().collect();
    assert!(counts.windows(2).any(|w| w == ["2", "2"]), "{out}");
    assert!(lines[first_line + 1].contains("note: first try"), "{out}");
    assert!(
        lines[second_line].contains("aborted: tripped ?[2Jby ?hand"),
        "{out}"
    );
    assert!(!out.contains('\u{1b}'), "no escape reaches the terminal");
    assert!(
        !out.contains('\u{202e}'),
        "no right-to-left override either"
    );
    assert!(out.contains("(1 other entries"), "{out}");
    assert!(out.contains("(1 links in"), "{out}");
    // show: the outcome, inputs and the results table with summary.json's ratio
    let o = hivc(&["show", parent.join("first").to_str().unwrap()]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        text.contains("campaign ") && text.contains("two modes at 1 Hz"),
        "{text}"
    );
    assert!(text.contains("outcome   completed"), "{text}");
    assert!(text.contains("note      first try"), "{text}");
    let summary = json(&parent.join("first/summary.json"));
    let pct = summary["runs"][1]["mean_enhancement_pct"].as_f64().unwrap();
    let row = text
        .lines()
        .find(|l| l.contains(" gcf1 "))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(row.contains(&format!("{pct:.1}")), "{pct} in `{row}`");
    assert!(text.contains("report.html"), "{text}");
    assert_eq!(
        file_names(&parent.join("first"), ""),
        before,
        "nothing written"
    );
    let o = hivc(&["show", parent.join("second").to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        text.contains("outcome   aborted: tripped ?[2Jby ?hand"),
        "{text}"
    );
    assert!(!text.contains('\u{1b}'), "no escape reaches the terminal");
    // not a campaign, nothing there: exit 2 with the path
    let o = hivc(&["show", parent.join("not-a-campaign").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("manifest.json: cannot read"));
    let o = hivc(&["ls", parent.join("nothing").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    // a damaged campaign is listed as damaged, with why
    std::fs::create_dir_all(parent.join("damaged")).unwrap();
    std::fs::write(parent.join("damaged/manifest.json"), b"{ not json").unwrap();
    let o = hivc(&["ls", parent.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        out.contains("damaged: damaged: ") && out.contains("not a campaign's manifest"),
        "{out}"
    );
    let empty = parent.join("not-a-campaign");
    let o = hivc(&["ls", empty.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("no campaign folders"));
}
