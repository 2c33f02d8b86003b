//! Bus load of a frame set at a given rate and bit rate, with worst-case bit stuffing.
//!
//! Classic CAN (11-bit ID): bits = 8n + 47 + ⌊(34 + 8n − 1)/4⌋ (Davis et al., 2007: 44 frame
//! bits + 3 bits interframe space, stuffing over the 34 + 8n stuffable bits).
//! CAN FD (11-bit ID, BRS): the arbitration phase (SOF..BRS, 17 bits, stuffed ⌊16/4⌋) and the
//! tail (CRC delimiter, ACK, EOF, IFS: 13 bits) run at the nominal rate; ESI, DLC, data
//! (stuffed), stuff count and CRC (17 bits up to 16 bytes, 21 above, fixed stuff bit per 4)
//! run at the data rate.

use crate::nodes::BusMap;

/// Worst-case bits of a classic frame with `len` payload bytes.
pub fn classic_frame_bits(len: usize) -> u64 {
    let n = len as u64 * 8;
    n + 47 + (34 + n - 1) / 4
}

/// Worst-case duration in seconds of a CAN FD frame with `len` bytes at the two bit rates.
pub fn fd_frame_time_s(len: usize, nominal_bps: f64, data_bps: f64) -> f64 {
    let n = len as f64 * 8.0;
    let arbitration = 17.0 + (16.0f64 / 4.0).floor();
    let tail = 13.0;
    let crc = if len <= 16 { 17.0 } else { 21.0 };
    let data = 5.0 + n + ((5.0 + n - 1.0) / 4.0).floor() + (4.0 + crc) + ((4.0 + crc) / 4.0).ceil();
    (arbitration + tail) / nominal_bps + data / data_bps
}

/// One periodic frame of a frame set.
#[derive(Debug, Clone, PartialEq)]
pub struct PeriodicFrame {
    pub name: String,
    pub bus: usize,
    pub len: usize,
    pub rate_hz: f64,
}

/// The bench's periodic frames at loop rate `loop_hz`, placed by `map`, from the generated
/// CAN map: SYNC on every bus, each device's samples and status and each valve's command at
/// the loop rate (the supply unit's every `SUPPLY_SYNC_DIVIDER`-th SYNC), every heartbeat at
/// `heartbeat_hz` (the controller's on every bus). NMT and EMCY are events, not load.
pub fn bench_frames(map: &BusMap, loop_hz: f64, heartbeat_hz: f64) -> Vec<PeriodicFrame> {
    use crate::dbc::{Owner, owner_of};
    let mut v = Vec::new();
    for m in crate::can_map::MESSAGES {
        if m.name == "NMT_Command" || m.name.ends_with("_EMCY") {
            continue;
        }
        let rate_hz = if m.name.ends_with("_Heartbeat") {
            heartbeat_hz
        } else if m.name.starts_with("SupplyUnit_") {
            loop_hz / crate::devices::SUPPLY_SYNC_DIVIDER as f64
        } else {
            loop_hz
        };
        // a device's frames (a valve's command too) on its bus; SYNC and the controller's
        // heartbeat on every bus
        let buses: Vec<usize> = match owner_of(m.name) {
            Some(Owner::Device(d)) => vec![map.of(d)],
            Some(Owner::Controller) | None => (0..map.bus_count()).collect(),
        };
        for bus in buses {
            v.push(PeriodicFrame {
                name: m.name.to_string(),
                bus,
                len: m.dlc as usize,
                rate_hz,
            });
        }
    }
    v
}

/// How long after the SYNC each valve's command (tested, disturbance) has arrived when the
/// controller sends it as soon as it has computed, in the worst case the bus carries a
/// cycle (`map` places the devices): on every bus the SYNC and then every device's TPDO
/// there, all queued at the SYNC (the supply's too, though it sends every tenth); the
/// controller's `turnaround_s` (receive, compute, send) once the last bus has carried its
/// TPDOs; then the two commands, the tested valve's first where they share a bus. Worst-case
/// bit stuffing, classic CAN at `bitrate_bps` or CAN FD with `fd_data_bps`; heartbeats,
/// which come every 100 ms, are left out.
pub fn command_arrival_s(
    map: &BusMap,
    bitrate_bps: f64,
    fd_data_bps: Option<f64>,
    turnaround_s: f64,
) -> [f64; 2] {
    let frame_s = |len: usize| match fd_data_bps {
        Some(d) => fd_frame_time_s(len, bitrate_bps, d),
        None => classic_frame_bits(len) as f64 / bitrate_bps,
    };
    let frames = bench_frames(map, 1.0, 1.0);
    let mut busy_s = vec![0.0; map.bus_count().max(1)];
    for f in &frames {
        if !f.name.ends_with("_Heartbeat") && !f.name.ends_with("_Command") {
            busy_s[f.bus] += frame_s(f.len);
        }
    }
    let ready_s = busy_s.iter().fold(0.0f64, |a, &b| a.max(b)) + turnaround_s;
    let mut t_s = vec![ready_s; busy_s.len()];
    let mut arrival_s = [ready_s; 2];
    for (i, name) in ["ValveT_Command", "ValveD_Command"].into_iter().enumerate() {
        if let Some(f) = frames.iter().find(|f| f.name == name) {
            t_s[f.bus] += frame_s(f.len);
            arrival_s[i] = t_s[f.bus];
        }
    }
    arrival_s
}

/// Load of each bus in percent (classic CAN at `bitrate_bps`).
pub fn classic_load_pct(frames: &[PeriodicFrame], bitrate_bps: f64) -> Vec<f64> {
    let buses = frames.iter().map(|f| f.bus).max().map_or(0, |b| b + 1);
    let mut load = vec![0.0; buses];
    for f in frames {
        load[f.bus] += classic_frame_bits(f.len) as f64 * f.rate_hz / bitrate_bps * 100.0;
    }
    load
}

/// Load of each bus in percent on CAN FD.
pub fn fd_load_pct(frames: &[PeriodicFrame], nominal_bps: f64, data_bps: f64) -> Vec<f64> {
    let buses = frames.iter().map(|f| f.bus).max().map_or(0, |b| b + 1);
    let mut load = vec![0.0; buses];
    for f in frames {
        load[f.bus] += fd_frame_time_s(f.len, nominal_bps, data_bps) * f.rate_hz * 100.0;
    }
    load
}

/// The same bench on one CAN FD bus with packed frames: one 64-byte frame carries every
/// loop-rate TPDO (8 + 8 + 6 + 8 + 8 + 8 bytes plus per-device echo), one 8-byte frame both
/// valve commands, plus SYNC and the heartbeats.
pub fn fd_packed_frames(loop_hz: f64, heartbeat_hz: f64) -> Vec<PeriodicFrame> {
    let mut v = vec![
        PeriodicFrame {
            name: "SYNC".into(),
            bus: 0,
            len: 1,
            rate_hz: loop_hz,
        },
        PeriodicFrame {
            name: "Packed_Commands".into(),
            bus: 0,
            len: 8,
            rate_hz: loop_hz,
        },
        PeriodicFrame {
            name: "Packed_Samples".into(),
            bus: 0,
            len: 48,
            rate_hz: loop_hz,
        },
    ];
    for i in 0..7 {
        v.push(PeriodicFrame {
            name: format!("Heartbeat_{i}"),
            bus: 0,
            len: 1,
            rate_hz: heartbeat_hz,
        });
    }
    v
}

/// The highest loop rate (Hz) at which every bus stays at or below `limit_pct`, for a frame
/// set whose loop-rate frames scale with the loop (heartbeats do not).
pub fn max_loop_hz(limit_pct: f64, load_at: impl Fn(f64) -> Vec<f64>) -> f64 {
    let (mut lo, mut hi) = (1.0, 1.0e6);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if load_at(mid).iter().all(|&l| l <= limit_pct) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classic_bit_counts_match_the_textbook() {
        assert_eq!(classic_frame_bits(0), 55);
        assert_eq!(classic_frame_bits(1), 65);
        assert_eq!(classic_frame_bits(8), 135);
    }

    /// The expectation from Davis, Burns, Bril and Lukkien (2007), "Controller Area Network
    /// (CAN) schedulability analysis: refuted, revisited and revised", eq. (1): a standard
    /// frame of s bytes takes at most 34 + 8s + 13 + ⌊(34 + 8s − 1)/4⌋ bit times, and the
    /// DBC's lengths (SYNC 1, valve status 8, force sample 6, position and supply samples 8,
    /// valve command 4 bytes).
    #[test]
    fn commands_arrive_after_the_cycle_s_tpdos_and_the_turnaround() {
        let bits = |s: u64| (34 + 8 * s + 13 + (34 + 8 * s - 1) / 4) as f64;
        let turnaround = 50e-6;
        // shipped map: bus 0 SYNC, valve T status, force, position T; bus 1 SYNC, valve D
        // status, position D, supply
        let bus0 = bits(1) + bits(8) + bits(6) + bits(8);
        let bus1 = bits(1) + bits(8) + bits(8) + bits(8);
        let ready = bus0.max(bus1) / 1e6 + turnaround;
        let a = command_arrival_s(&BusMap::default(), 1e6, None, turnaround);
        let want = ready + bits(4) / 1e6;
        assert!(
            (a[0] - want).abs() < 1e-12 && (a[1] - want).abs() < 1e-12,
            "{a:?}"
        );
        assert!((a[0] - 615e-6).abs() < 1e-12, "{a:?}");
        // one bus: everything in a row, the disturbance valve's command behind the tested one's
        let one = bits(1) + 2.0 * bits(8) + bits(6) + 3.0 * bits(8);
        let s = command_arrival_s(&BusMap::SINGLE, 1e6, None, turnaround);
        let first = one / 1e6 + turnaround + bits(4) / 1e6;
        assert!((s[0] - first).abs() < 1e-12, "{s:?}");
        assert!((s[1] - first - bits(4) / 1e6).abs() < 1e-12, "{s:?}");
        // CAN FD at 1/5 Mbit/s with the same frames: the arbitration phases at 1 Mbit/s
        // stay, the data phases shrink
        let fd = command_arrival_s(&BusMap::SINGLE, 1e6, Some(5e6), turnaround);
        assert!(fd[1] < 0.6 * s[1] && fd[0] < fd[1], "{fd:?}");
    }

    #[test]
    fn fd_with_brs_is_faster_than_classic_for_8_bytes() {
        let fd = fd_frame_time_s(8, 1e6, 5e6);
        let classic = classic_frame_bits(8) as f64 / 1e6;
        assert!(fd < classic, "{fd} vs {classic}");
        assert!(fd_frame_time_s(64, 1e6, 5e6) > fd);
    }

    #[test]
    fn default_map_stays_at_or_below_60_pct_per_bus_at_1_khz() {
        let frames = bench_frames(&BusMap::default(), 1000.0, 10.0);
        let load = classic_load_pct(&frames, 1e6);
        assert_eq!(load.len(), 2);
        for l in &load {
            assert!(*l <= 60.0, "{load:?}");
        }
        // and the same frames on one bus would not fit
        let single = classic_load_pct(&bench_frames(&BusMap::SINGLE, 1000.0, 10.0), 1e6);
        assert!(single[0] > 60.0);
    }

    #[test]
    fn max_rate_is_where_the_load_meets_the_limit() {
        let hz = max_loop_hz(60.0, |hz| {
            classic_load_pct(&bench_frames(&BusMap::default(), hz, 10.0), 1e6)
        });
        let at = classic_load_pct(&bench_frames(&BusMap::default(), hz, 10.0), 1e6);
        assert!((at.iter().cloned().fold(0.0, f64::max) - 60.0).abs() < 0.01);
    }
}
