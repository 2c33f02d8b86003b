//! Where the inputs are found: a profile's bench and plant files next to it (or the shipped
//! ones, built in), CSV trajectories relative to the profile, from any working folder.

use crate::common::*;

use std::process::Command;

fn hivc_in(dir: &std::path::Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_hivc-bench"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("run hivc-bench")
}

#[test]
fn a_profile_runs_from_any_folder_with_the_files_next_to_it() {
    let elsewhere = tmp("elsewhere");
    let _ = std::fs::remove_dir_all(&elsewhere);
    std::fs::create_dir_all(&elsewhere).unwrap();
    // the shipped profile by its absolute path: bench and plant next to it
    let out = elsewhere.join("out-shipped");
    let smoke = repo("bench-profiles/smoke.toml");
    let o = hivc_in(
        &elsewhere,
        &[
            "run",
            smoke.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = json(&out.join("manifest.json"));
    assert_eq!(
        m["bench_file"].as_str().unwrap(),
        repo("bench-profiles/bench.toml").to_str().unwrap()
    );
    assert_eq!(
        m["plant_file"].as_str().unwrap(),
        repo("bench-profiles/plant.toml").to_str().unwrap()
    );

    // a profile folder of its own: its bench.toml (another gain), a CSV trajectory beside it
    let folder = elsewhere.join("study");
    std::fs::create_dir_all(folder.join("traj")).unwrap();
    let bench = std::fs::read_to_string(repo("bench-profiles/bench.toml"))
        .unwrap()
        .replace("kp = 0.25 ", "kp = 0.2 ");
    std::fs::write(folder.join("bench.toml"), bench).unwrap();
    std::fs::write(folder.join("traj/x.csv"), "t_s,x_mm\n0,0\n0.5,1\n1.0,0\n").unwrap();
    std::fs::write(
        folder.join("p.toml"),
        "name = \"own\"\n[[runs]]\ndisturbance = { type = \"csv\", file = \"traj/x.csv\" }\nmode = \"none\"\n",
    )
    .unwrap();
    let out = elsewhere.join("out-own");
    let o = hivc_in(
        &elsewhere,
        &["check", "study/p.toml", "--out", out.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let note = "kp lowered to 0.2 after the new accumulator";
    let o = hivc_in(
        &elsewhere,
        &[
            "run",
            "study/p.toml",
            "--out",
            out.to_str().unwrap(),
            "--note",
            note,
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = json(&out.join("manifest.json"));
    assert_eq!(m["bench_file"], "study/bench.toml");
    assert_eq!(m["plant_file"], "(built-in plant.toml)");
    // traceability: the note, the effective gains, the commit, the host, the inputs kept
    assert_eq!(m["note"], note);
    assert!(
        m.get("beyond_margin").is_none(),
        "a campaign inside its margin"
    );
    assert_eq!(m["bench"]["force_loop"]["kp"], 0.2);
    assert!(
        m["git_commit"].as_str().unwrap().len() >= 7,
        "{}",
        m["git_commit"]
    );
    assert!(!m["kernel"].as_str().unwrap().is_empty());
    let inputs = m["inputs"].as_array().unwrap();
    let roles: Vec<&str> = inputs.iter().map(|i| i["role"].as_str().unwrap()).collect();
    assert_eq!(roles, ["profile", "bench", "plant", "trajectory"]);
    for i in inputs {
        let copy = std::fs::read(out.join(i["copy"].as_str().unwrap())).unwrap();
        let src = i["source"].as_str().unwrap();
        if !src.starts_with("(built-in") {
            assert_eq!(copy, std::fs::read(elsewhere.join(src)).unwrap(), "{src}");
        }
        assert_eq!(i["sha256"].as_str().unwrap().len(), 64);
    }
    assert_eq!(
        std::fs::read(out.join("inputs/plant.toml")).unwrap(),
        std::fs::read(repo("bench-profiles/plant.toml")).unwrap(),
        "the built-in plant is the shipped file"
    );
    // a note with control characters is refused before anything moves
    let o = hivc_in(&elsewhere, &["run", "study/p.toml", "--note", "a\u{7}b"]);
    assert_eq!(o.status.code(), Some(2));
    // and the refusal names the character without printing it (nor an escape, nor a
    // right-to-left override that would turn the line around)
    for (note, code) in [("a\u{1b}[2Jb", "U+001B"), ("ab\u{202e}cd", "U+202E")] {
        let o = hivc_in(&elsewhere, &["run", "study/p.toml", "--note", note]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains(code) && !err.contains('\u{1b}') && !err.contains('\u{202e}'),
            "{err}"
        );
    }

    // nothing next to it: the shipped configuration, built in
    let bare = elsewhere.join("bare");
    std::fs::create_dir_all(&bare).unwrap();
    std::fs::copy(&smoke, bare.join("smoke.toml")).unwrap();
    let out = elsewhere.join("out-bare");
    let o = hivc_in(
        &bare,
        &["run", "smoke.toml", "--out", out.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = json(&out.join("manifest.json"));
    assert_eq!(m["bench_file"], "(built-in bench.toml)");
    // the built-in bench is the shipped file: the same CSVs as the shipped run
    let (a, b) = (csvs(&elsewhere.join("out-shipped")), csvs(&out));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(std::fs::read(x).unwrap(), std::fs::read(y).unwrap());
    }
    // a rig command from a folder without bench-profiles uses the built-in bench
    let o = hivc_in(&bare, &["busload"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
