//! The operator's hold end to end on the in-process emulator: a hold past
//! `timeouts.max_hold_s` ends that run safely and invalid ("held … by the operator"), never
//! the campaign; the campaign waits for the operator's word (continue, skip the next run,
//! quit) and the manifest says who did what. A limit's hold past it still ends the campaign.

use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::time::Duration;

use crate::campaign::play::{Options, run_campaign};
use crate::campaign::telemetry::{Screen, TuiMsg};
use crate::output::manifest::CampaignReason;
use crate::output::outdir::{OutDir, Reuse};
use crate::rt::cycle::{AfterHold, Outcome};
use crate::rt::trip::Requester;

const PROFILE: &str = r#"name = "held"
[defaults]
settle_s = 0.2
[[runs]]
disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.2, hold_s = 0.3 }
mode = "none"
[[runs]]
disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.2, hold_s = 0.3 }
mode = "gcf1"
[[runs]]
disturbance = { type = "step", amplitude_mm = 1.0, at_s = 0.2, hold_s = 0.3 }
mode = "compound"
"#;

/// Plays PROFILE with the hold key down from the start and `answers` given in turn to the
/// questions the campaign asks; the events in order ((held, next): asked; (MAX, next):
/// answered; (i, MAX): run i started), the outcome and the folder.
fn held_campaign(
    name: &str,
    answers: &[AfterHold],
) -> (
    Vec<(usize, usize)>,
    crate::campaign::play::CampaignOutcome,
    std::path::PathBuf,
) {
    let cfg = bench_config::BenchConfig::parse_edited(
        bench_config::DEFAULT_BENCH_TOML,
        std::path::Path::new("bench.toml"),
        |raw| raw.timeouts.max_hold_s = 1.5,
    )
    .unwrap();
    let plan =
        crate::plan::profile::parse(PROFILE, std::path::Path::new("held.toml"), &cfg).unwrap();
    let (samples, _sample_rx) = mpsc::sync_channel(1 << 16);
    let (lifecycle, lrx) = mpsc::channel();
    let mut opts = Options::new(vcan_sim::PlantParams::default(), true);
    opts.screen = Some(Screen { samples, lifecycle });
    opts.flags.hold.store(true, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("hivc-held-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let flags = opts.flags.clone();
    let answers = answers.to_vec();
    let asker = std::thread::spawn(move || {
        let mut asked = Vec::new();
        let mut answers = answers.into_iter();
        while let Ok(msg) = lrx.recv_timeout(Duration::from_secs(60)) {
            match msg {
                TuiMsg::WaitingAfterHold {
                    held_index,
                    next_index,
                    ..
                } => {
                    asked.push((held_index, next_index));
                    // the operator takes a moment: the campaign must wait for it
                    std::thread::sleep(Duration::from_millis(100));
                    answers.next().unwrap_or(AfterHold::Continue).say(&flags);
                    asked.push((usize::MAX, next_index));
                }
                TuiMsg::RunStarted { index, .. } => asked.push((index, usize::MAX)),
                TuiMsg::CampaignDone { .. } => break,
                _ => {}
            }
        }
        asked
    });
    let mut out = OutDir::open(&dir, Reuse::Refuse).unwrap();
    let o = run_campaign(&plan, &cfg, &opts, &mut out, &mut |_, _| {}).unwrap();
    (asker.join().unwrap(), o, dir)
}

#[test]
fn an_operators_hold_ends_the_run_not_the_campaign_and_the_campaign_waits() {
    let (asked, o, dir) = held_campaign("continue", &[AfterHold::Continue]);
    assert!(o.completed(), "{:?}", o.reason);
    // run 1 was held (the key was down from the start); the question came after it and
    // run 2 started only once it was answered
    let m = usize::MAX;
    assert_eq!(asked, [(1, m), (1, 2), (m, 2), (2, m), (3, m)]);
    let e = &o.entries;
    assert_eq!(e[0].outcome, Outcome::Held);
    assert!(!e[0].valid && e[0].mean_enhancement_pct.is_none());
    assert!(
        e[0].validity_text.contains("held 1.5 s by the operator"),
        "{}",
        e[0].validity_text
    );
    // the hold key is let go with the run: the later runs play and score
    assert!(e[1..].iter().all(|e| e.outcome == Outcome::Completed));
    assert!(e[1].valid, "{}", e[1].validity_text);
    let m: serde_json::Value = serde_json::from_str(&read_manifest(&dir)).unwrap();
    assert_eq!(m["outcome"], "completed");
    assert_eq!(m["runs"][0]["outcome"], "held");
    assert_eq!(m["runs"][0]["trip"]["cause"]["kind"], "operator_held");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn after_a_held_run_the_operator_can_skip_the_next_one_or_quit() {
    let (asked, o, dir) = held_campaign("skip", &[AfterHold::SkipNext, AfterHold::Continue]);
    assert!(o.completed(), "{:?}", o.reason);
    // asked before run 2, which was skipped unstarted, and again before run 3
    let m = usize::MAX;
    assert_eq!(asked, [(1, m), (1, 2), (m, 2), (1, 3), (m, 3), (3, m)]);
    assert_eq!(o.entries[1].outcome, Outcome::Skipped);
    assert!(o.entries[1].csv.is_none(), "never started: no log");
    assert_eq!(o.entries[2].outcome, Outcome::Completed);
    let _ = std::fs::remove_dir_all(dir);

    let (asked, o, dir) = held_campaign("quit", &[AfterHold::Quit]);
    assert_eq!(asked, [(1, m), (1, 2), (m, 2)]);
    assert_eq!(o.entries.len(), 1, "nothing after the quit");
    match &o.reason {
        Some(CampaignReason::StoppedBetweenRuns { next_index, by, .. }) => {
            assert_eq!((*next_index, *by), (2, Requester::Operator));
        }
        other => panic!("{other:?}"),
    }
    let m: serde_json::Value = serde_json::from_str(&read_manifest(&dir)).unwrap();
    assert!(
        m["reason_text"]
            .as_str()
            .unwrap()
            .contains("stop requested by the operator before run 2"),
        "{}",
        m["reason_text"]
    );
    let _ = std::fs::remove_dir_all(dir);
}

fn read_manifest(dir: &std::path::Path) -> String {
    bench_config::fsio::read_text(
        &dir.join("manifest.json"),
        bench_config::fsio::Kind::Summary,
    )
    .unwrap()
}
