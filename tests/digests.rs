//! The lock-step logs of the paper's Table 2 and Table 3 campaigns, pinned by their SHA-256
//! (tests/data/paper-table-digests.txt): a refactoring that changes a single bit of any run's
//! CSV fails here. A change of the model or the controller that is meant updates the file in
//! a commit that says why.

use sha2::{Digest, Sha256};

use crate::common::{hivc, repo, tmp};

fn digests_of(dir: &std::path::Path) -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.starts_with("run-") && n.ends_with(".csv")
        })
        .map(|p| {
            let hex: String = Sha256::digest(std::fs::read(&p).unwrap())
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect();
            (p.file_name().unwrap().to_string_lossy().into_owned(), hex)
        })
        .collect();
    v.sort();
    v
}

#[test]
fn table_2_and_3_logs_are_bit_identical_to_their_pinned_digests_and_docs_tables() {
    let pinned = std::fs::read_to_string(repo("tests/data/paper-table-digests.txt")).unwrap();
    for table in ["table2", "table3"] {
        let out = tmp(&format!("digests-{table}"));
        let _ = std::fs::remove_dir_all(&out);
        let profile = format!("bench-profiles/paper-{table}.toml");
        let o = hivc(&[
            "run",
            &profile,
            "--out",
            out.to_str().unwrap(),
            "--lockstep",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        docs_table_matches(table, &String::from_utf8_lossy(&o.stdout));
        let mut want: Vec<(String, String)> = pinned
            .lines()
            .filter_map(|l| l.strip_prefix(&format!("{table} ")))
            .map(|l| {
                let (hex, name) = l.split_once("  ").unwrap();
                (name.to_string(), hex.to_string())
            })
            .collect();
        want.sort();
        assert!(want.len() >= 18, "{table}: {} pinned logs", want.len());
        let got = digests_of(&out);
        let changed: Vec<&String> = want
            .iter()
            .zip(&got)
            .filter(|(w, g)| w != g)
            .map(|(w, _)| &w.0)
            .collect();
        assert_eq!(
            got.len(),
            want.len(),
            "{table}: {} logs, {} pinned",
            got.len(),
            want.len()
        );
        assert!(
            changed.is_empty(),
            "{table}: these logs changed: {changed:?}"
        );
        let _ = std::fs::remove_dir_all(&out);
    }
}

/// The table in docs/results.md marked `table` is the run's results table (without the
/// validity column, which is empty for these campaigns).
fn docs_table_matches(table: &str, stdout: &str) {
    let doc = std::fs::read_to_string(repo("docs/results.md")).unwrap();
    let marker = format!(": {table} -->");
    let at = doc
        .find(&marker)
        .unwrap_or_else(|| panic!("docs/results.md has no table marked `{table}`"));
    let block = &doc[at..];
    let start = block.find("```\n").unwrap() + 4;
    let end = start + block[start..].find("```").unwrap();
    let want: Vec<&str> = block[start..end].lines().map(str::trim_end).collect();
    let got: Vec<String> = stdout
        .lines()
        .take_while(|l| !l.trim().is_empty() && !l.starts_with("outputs:"))
        .map(|l| {
            l.trim_end()
                .trim_end_matches("validity")
                .trim_end()
                .to_string()
        })
        .collect();
    assert_eq!(
        got, want,
        "docs/results.md's {table} table differs from the run: regenerate it from `hivc-bench run bench-profiles/paper-{table}.toml`"
    );
}
