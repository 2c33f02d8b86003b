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
