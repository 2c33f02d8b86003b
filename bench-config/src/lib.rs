//! The bench configuration (`bench.toml`): one schema for hivc-bench and vcan-sim. The raw
//! serde form is turned, once, into a validated `BenchConfig` whose fields can only be read:
//! every number finite and inside its documented range, cross-field rules checked (supply
//! above return, heartbeat timeouts longer than heartbeat periods, gain bounds ≥ 1, node IDs
//! distinct, the CAN map's bus load at the loop rate ≤ 100 %). Errors name `file:line:col`.

pub mod boot;
pub mod faults;
pub mod fsio;
pub mod limits;
pub mod located;
pub mod schema_types;

use std::path::Path;

use serde::{Deserialize, Serialize};

use drivers::busload;
use drivers::nodes::{BusMap, Device, NodeIds, PerDevice};
pub use limits::{Action, Detector, Direction, LimitId, Limits, RawLimit, RawLimits};
use located::{Checker, ConfigErrors, FieldPath};

/// Which buses the controller talks to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BusConfig {
    /// `["sim"]` for the in-process emulator, or one or two SocketCAN interface names.
    pub interfaces: Vec<String>,
    /// CAN FD sockets (the interfaces need MTU 72).
    pub fd: bool,
    /// Nominal (arbitration) bit rate.
    pub bitrate_bps: f64,
    /// CAN FD data-phase bit rate (FD only; default 5 Mbit/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data_bitrate_bps: Option<f64>,
    /// Which bus each device sits on (index into `interfaces`; folded onto bus 0 when fewer).
    #[schemars(with = "schema_types::BusMapSchema")]
    pub map: BusMap,
    /// The SYNC counter's overflow value (CiA 301 0x1019, written into every device at
    /// boot): SYNC frames count 1..=this; 0: SYNC carries no counter (then no layout may
    /// have a SYNC echo). 2..=240.
    #[serde(default = "default_sync_counter")]
    pub sync_counter: u8,
}

fn default_sync_counter() -> u8 {
    240
}

/// Loop timing and real-time settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LoopConfig {
    /// Cycles per second of the one loop that runs both force and position loops (SYNC rate).
    pub rate_hz: f64,
    /// Real time: the TPDO set is awaited until this fraction of the period.
    pub rx_deadline_fraction: f64,
    /// SCHED_FIFO priority of the loop thread, 1..=99.
    pub priority: u8,
    /// CPU to pin the loop thread to; -1 for none.
    pub cpu: i32,
    /// Lock all memory (mlockall) in real-time mode, so that no page fault lands in the cycle.
    pub mlock: bool,
    /// Lock-step: how long (wall) to wait for the full TPDO set before the bench counts as dead.
    pub lockstep_rx_timeout_s: f64,
}

fn default_device_heartbeat_s() -> f64 {
    0.1
}
fn default_max_hold_s() -> f64 {
    10.0
}

/// Watchdog timeouts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Timeouts {
    /// The controller's own heartbeat period.
    pub heartbeat_period_s: f64,
    /// The devices' heartbeat producer period (the emulator's; a real device's is set by SDO).
    #[serde(default = "default_device_heartbeat_s")]
    pub device_heartbeat_period_s: f64,
    /// A heartbeat older than this is a trip (the controller's, for the valves' own watchdog,
    /// and each device's, for the controller's).
    pub heartbeat_timeout_s: f64,
    /// NMT start to every device operational with a full TPDO set.
    pub startup_timeout_s: f64,
    /// A device's TPDO missing this many cycles in a row is a trip.
    pub tpdo_stale_cycles: u32,
    /// This many overruns (at most 64) within 1000 cycles is a trip; 0 = off.
    pub overrun_burst: u32,
    /// A sensor reading bit-identical this many cycles in a row is stuck.
    pub stuck_cycles: u32,
    /// A `hold` limit releases the profile this long after its value is back inside.
    pub hold_release_s: f64,
    /// Holds longer than this in all stop the run: a limit's ends the campaign, the
    /// operator's only the run (invalid; the screen's campaign waits for the operator).
    #[serde(default = "default_max_hold_s")]
    pub max_hold_s: f64,
}

/// Force PID on the voltage error U_e = K_F (F_r − F).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ForceLoopConfig {
    /// Force sensor gain K_F (Table 1): the loop works on the voltage error U_e = K_F·(F_r −
    /// F).
    pub k_f_v_per_n: f64,
    /// Proportional gain on U_e (V/V).
    pub kp: f64,
    /// Integral gain on U_e (V/(V·s)); a slow integrator stretches settling (docs/model.md §5).
    pub ki: f64,
    /// Derivative gain (V·s/V), on the measured force, not on the error.
    pub kd: f64,
    /// Time constant of the first-order filter on the derivative.
    pub derivative_filter_s: f64,
    /// Tested valve command limit (the amplifier's input range).
    pub output_limit_v: f64,
    /// Fraction of the leakage feed-forward: the valve opening that replaces the oil leaking
    /// across the piston at the load pressure the set-point asks for
    /// (`plant_constants.c_ip_m3_s_pa`), so that a preload costs no static error without an
    /// integrator (docs/model.md §5). 0 = off (a file without it, as before it existed).
    #[serde(default)]
    pub leakage_ff: f64,
}

/// Disturbance position loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceLoopConfig {
    /// Proportional gain of the disturbance rod's position loop.
    pub kp_v_per_m: f64,
    /// Integral gain of the position loop.
    pub ki_v_per_m_s: f64,
    /// Fraction of the profile's velocity fed forward (divided by the valve-cylinder's no-load
    /// velocity gain).
    pub velocity_ff: f64,
    /// Disturbance valve command limit.
    pub output_limit_v: f64,
}

/// What the compensators know of the plant (Table 1); the controller's model may differ
/// from the emulated truth on purpose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlantConstants {
    /// Piston area A_p the compensators assume.
    pub a_p_m2: f64,
    /// Spool gain K_sv the compensators assume.
    pub k_sv_m_per_v: f64,
    /// Orifice flow coefficient K_d the compensators assume (m²/s per √Pa).
    pub k_d: f64,
    /// Nominal supply pressure the compensators assume.
    pub p_s_pa: f64,
    /// Return pressure the compensators assume.
    pub p_0_pa: f64,
    /// Valve natural frequency the compensators assume (Gcf1's second-order term).
    pub omega_rad_s: f64,
    /// Valve damping ratio the compensators assume.
    pub zeta: f64,
    /// Internal (cross-piston) leakage coefficient the leakage feed-forward assumes
    /// (Table 1's C_ip; a file without it has Table 1's value).
    #[serde(default = "default_c_ip_m3_s_pa")]
    pub c_ip_m3_s_pa: f64,
}

/// Table 1's internal leakage coefficient C_ip.
fn default_c_ip_m3_s_pa() -> f64 {
    2.38e-13
}

/// A compensator model constant that does not exist (a `model.*` factor in a profile).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown model constant `{name}` (known: {})", PlantConstants::FIELDS.join(", "))]
pub struct UnknownModelConstant {
    pub name: String,
}

impl PlantConstants {
    /// The names a profile's `model.<name>` factor may scale; `flow_gain` is K_sv·K_d
    /// (it scales K_d, so every flow gain the compensators compute scales by the factor).
    pub const FIELDS: [&'static str; 9] = [
        "a_p_m2",
        "k_sv_m_per_v",
        "k_d",
        "flow_gain",
        "p_s_pa",
        "p_0_pa",
        "omega_rad_s",
        "zeta",
        "c_ip_m3_s_pa",
    ];

    /// These constants with `name` multiplied by `factor`: the compensators' model of the
    /// plant made wrong on purpose (robustness against their own model errors).
    pub fn scaled(&self, name: &str, factor: f64) -> Result<Self, UnknownModelConstant> {
        let mut k = *self;
        let f = match name {
            "a_p_m2" => &mut k.a_p_m2,
            "k_sv_m_per_v" => &mut k.k_sv_m_per_v,
            "k_d" | "flow_gain" => &mut k.k_d,
            "p_s_pa" => &mut k.p_s_pa,
            "p_0_pa" => &mut k.p_0_pa,
            "omega_rad_s" => &mut k.omega_rad_s,
            "zeta" => &mut k.zeta,
            "c_ip_m3_s_pa" => &mut k.c_ip_m3_s_pa,
            _ => {
                return Err(UnknownModelConstant {
                    name: name.to_string(),
                });
            }
        };
        *f *= factor;
        Ok(k)
    }
}

/// Where Gcf1 takes the load pressure from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum LoadPressureSource {
    Measured,
    Force,
}

/// Gcf1 settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Gcf1Config {
    /// Order of the Butterworth low-pass on the measured X_L (the paper: 2).
    pub filter_order: u32,
    /// Cut-off of that low-pass.
    pub cutoff_hz: f64,
    /// c in the flow gain: 1 is the paper's literal Eq. 9, 2 the flow-consistent one
    /// (docs/model.md §2).
    pub flow_constant: f64,
    /// Add the acceleration term of Eq. 9 (noise-amplifying; off as in the paper).
    pub second_order: bool,
    /// Where p̂_L comes from: `measured` (p_A − p_B of the tested side) or `force` (F/A_p).
    pub load_pressure: LoadPressureSource,
}

/// Gcf2 settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Gcf2Config {
    /// Adaptation gain γ_a of K_ad (MIT rule on ½U_e²).
    pub gamma: f64,
    /// Leakage σ_a pulling K_ad back to its initial value.
    pub leakage_per_s: f64,
    /// K_ad at the start of a run (and where the leakage pulls it).
    pub k_adapt_initial_pa: f64,
    /// Upper bound of K_ad (projection onto [0, max]).
    pub k_adapt_max_pa: f64,
    /// K_ad adapts only on the force error beyond this many standard deviations of its
    /// noise, estimated online (0: on all of it, as a file without it): noise alone must not
    /// drive it to its bound.
    #[serde(default)]
    pub dead_zone_sigmas: f64,
}

/// Gcf3 settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Gcf3Config {
    /// Adaptation rate of Kp (gradient of ½e² with the plant's sign).
    pub gamma_p: f64,
    /// Adaptation rate of Ki.
    pub gamma_i: f64,
    /// Adaptation rate of Kd.
    pub gamma_d: f64,
    /// Leakage σ_g pulling each gain back to its nominal value.
    pub leakage_per_s: f64,
    /// β: each gain stays within [K0, β·K0]; `hivc-bench margin` measures the gain margin it
    /// must stay below.
    pub max_gain_ratio: f64,
    /// The gains adapt only on the force error beyond this many standard deviations of its
    /// noise, estimated online (0: on all of it, as a file without it).
    #[serde(default)]
    pub dead_zone_sigmas: f64,
}

/// Disturbance-command feed-forward settings (bench-only).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CrossFfConfig {
    /// Fraction of the disturbance valve's command mirrored onto the tested valve (bench-only
    /// mode `cross_ff`).
    pub gain: f64,
}

/// Where the own-motion feed-forward takes the rod speed from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum VelocitySource {
    /// The position sensor's speed channel (CiA 406 speed), filtered.
    Sensor,
    /// The filtered position, differenced.
    Position,
}

/// Own-motion feed-forward settings (beyond the paper, realisable on a robot joint: only
/// the tested cylinder's own sensors). Defaults are the tuned values of `bench.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct OwnFfConfig {
    /// Where the tested rod's speed comes from: `sensor` (the speed channel) or `position` (the
    /// difference of x_T).
    pub velocity_source: VelocitySource,
    /// Order of the Butterworth low-pass on the speed estimate.
    pub filter_order: u32,
    /// Butterworth cut-off of the speed estimate.
    pub cutoff_hz: f64,
    /// c in the flow gain: 2 is flow-consistent (both metering edges), 1 the paper's Eq. 9.
    pub flow_constant: f64,
    /// Fraction of the continuity flow fed forward.
    pub gain: f64,
    /// Prediction horizon: the CAN period plus the valve's lag.
    pub lead_s: f64,
    /// The impact reaction: volts per newton of force-error change per tick, while the
    /// error changes faster than `impact_rate_n_s` (0: off).
    pub impact_gain: f64,
    /// How fast the force error must change for the impact reaction to fire, at least (above
    /// the sines' error rates and the nominal sensor noise).
    pub impact_rate_n_s: f64,
    /// The threshold also stays this many standard deviations above the force error's rate
    /// noise, estimated online from the quiet ticks (0: the fixed threshold alone).
    pub impact_noise_sigmas: f64,
    /// Time constant of that noise estimate.
    pub impact_noise_window_s: f64,
    /// After a kick the reaction rests this long (it must not answer its own effect).
    pub impact_refractory_s: f64,
}

impl Default for OwnFfConfig {
    fn default() -> Self {
        Self {
            velocity_source: VelocitySource::Sensor,
            filter_order: 2,
            cutoff_hz: 60.0,
            flow_constant: 2.0,
            gain: 1.0,
            lead_s: 0.0,
            impact_gain: 0.01,
            impact_rate_n_s: 3.0e4,
            impact_noise_sigmas: 5.0,
            impact_noise_window_s: 0.5,
            impact_refractory_s: 0.1,
        }
    }
}

fn default_rest_force_n() -> f64 {
    500.0
}
fn default_rest_position_m() -> f64 {
    0.005
}

/// Start-up and shut-down timing and the plausibility of the bench at rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SequenceConfig {
    /// Ramp of the force set-point from the force at rest to its first value, after enabling.
    pub ramp_s: f64,
    /// Taper of both commands to zero at the end of a run or on a `stop`.
    pub taper_s: f64,
    /// Both valves must report active this soon after the enable command.
    pub enable_timeout_s: f64,
    /// Before enabling: |force| at rest must be below this.
    #[serde(default = "default_rest_force_n")]
    pub rest_force_max_n: f64,
    /// Before enabling: both rods within this of mid-stroke.
    #[serde(default = "default_rest_position_m")]
    pub rest_position_max_m: f64,
}

/// What one campaign may ask for, so that no input runs for ever or fills the disk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Caps {
    /// Longest run (bench time, start-up to the end of the taper).
    pub max_run_s: f64,
    /// Most runs in one campaign (after expanding matrices and repetitions).
    pub max_runs: u64,
}

impl Default for Caps {
    fn default() -> Self {
        Self {
            max_run_s: 86_400.0,
            max_runs: 100_000,
        }
    }
}

/// The CANopen devices' descriptions and how they are asked (SDO) before a campaign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct DevicesConfig {
    /// Each node's EDS (device name as in `[nodes]` → file, relative to the working
    /// directory); a node left out uses the shipped description of its emulated device.
    pub eds: std::collections::BTreeMap<String, std::path::PathBuf>,
    /// Serial numbers (0x1018:4) the devices must have, if given.
    pub serial: std::collections::BTreeMap<String, u32>,
    /// Compare every node's device type and identity with its EDS before a campaign.
    pub check_identity: bool,
    /// How long one SDO answer may take, and how often it is asked again.
    pub sdo_timeout_s: f64,
    /// How many times an SDO request that timed out is asked again.
    pub sdo_retries: u32,
    /// How long to wait for a node's boot-up message (or heartbeat) after a reset, and how
    /// many NMT reset-node commands to send to a node that stays silent (some devices send
    /// no boot-up message until reset).
    pub boot_timeout_s: f64,
    /// How many NMT reset-node commands a silent node gets before it is refused.
    pub boot_resets: u32,
    /// Write heartbeat, SYNC and PDO configuration into every node at boot (CiA 302 style).
    pub configure: bool,
    /// Per-node overrides of the timeouts (device name → values).
    pub per_node: std::collections::BTreeMap<String, NodeTimeouts>,
    /// Per device, objects written at boot after the communication set-up, in order, each
    /// read back (`sdo = { position_t = [{ index = 0x6200, type = "u16", value = 0 }] }`).
    pub sdo: std::collections::BTreeMap<String, Vec<boot::RawSdoWrite>>,
    /// The CiA 408 control mode written into each valve's 0x6043 at boot (2: spool position
    /// closed loop, what the bench's valves do; 1: open loop).
    pub valve_control_mode: i64,
    /// Per device, what an EMCY does (default: an error e-stops, a warning indicates).
    pub emcy: std::collections::BTreeMap<String, boot::EmcyPolicy>,
}

/// One node's own SDO and boot timeouts (slow devices).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema, Default)]
#[serde(deny_unknown_fields, default)]
pub struct NodeTimeouts {
    pub sdo_timeout_s: Option<f64>,
    pub boot_timeout_s: Option<f64>,
}

/// The load cell's zero and sign, as `hivc-bench tare` measured them: the controller uses
/// force = sign × (reading − offset).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct TareConfig {
    /// The load cell's reading at zero force (written by `hivc-bench tare --write`).
    pub force_offset_n: f64,
    /// +1, or −1 for a load cell mounted the other way round.
    pub force_sign: f64,
}

impl Default for TareConfig {
    fn default() -> Self {
        Self {
            force_offset_n: 0.0,
            force_sign: 1.0,
        }
    }
}

impl TareConfig {
    /// The tared force from a reading.
    pub fn apply(&self, reading_n: f64) -> f64 {
        self.force_sign * (reading_n - self.force_offset_n)
    }
}

/// How each device's TPDO is mapped (0x1A00), written into the devices at boot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PdoConfig {
    /// `hivc`: the DBC layout with a SYNC echo; `cia`: profile objects only.
    #[schemars(with = "schema_types::PresetName")]
    pub layout: drivers::pdo::Preset,
    /// Per device, an explicit mapping (`"IIII:SS/BITS"` entries) instead of the layout's.
    pub tpdo: std::collections::BTreeMap<String, Vec<String>>,
    /// Per device, the vendor's own objects a mapping may use beside the profile's
    /// (`vendor = { valve_t = [{ index = 0x3204, bits = 16, signed = true, quantity =
    /// "pressure_a", factor = 1000.0 }] }`).
    pub vendor: std::collections::BTreeMap<String, Vec<RawVendorObject>>,
    /// When the valves act on their command (RPDO1's transmission type, 0x1400:2, written
    /// at boot): `sync` at the next SYNC, one period after the sample it was computed from
    /// (CiA 301 type 1); `on_receipt` as soon as it arrives, right after the computation
    /// (type 255): the cycle's TPDOs, the controller's turnaround and the command frames
    /// later (615 µs on the shipped two buses at 1 Mbit/s).
    pub valve_rpdo: RpdoTiming,
}

/// When a valve acts on its RPDO (CiA 301 0x1400:2).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum RpdoTiming {
    /// Transmission type 1: applied at the next SYNC.
    #[default]
    Sync,
    /// Transmission type 255 (asynchronous): applied on receipt.
    OnReceipt,
}

impl RpdoTiming {
    /// RPDO1's transmission type (0x1400:2).
    pub fn transmission_type(self) -> u8 {
        match self {
            RpdoTiming::Sync => 1,
            RpdoTiming::OnReceipt => 255,
        }
    }
}

/// The controller's time from the last TPDO of a cycle to its commands on the bus (receive,
/// compute, send): an allowance above the loop's measured compute p99 of 3–5 µs
/// (docs/performance.md) for the kernel's socket path, used where the bench's timing is
/// modelled (the emulator's lock-step arrival of the commands).
pub const CONTROLLER_TURNAROUND_S: f64 = 50e-6;

/// A vendor's object the bench maps: what it carries and how it scales
/// (value = raw × factor + offset, in the quantity's SI unit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawVendorObject {
    /// Object index (hex: `0x3204`).
    pub index: u16,
    /// Sub-index.
    #[serde(default)]
    pub sub: u8,
    /// Its length: 8, 16, 24 or 32.
    pub bits: u8,
    /// A signed integer (INTEGERn) rather than unsigned.
    #[serde(default)]
    pub signed: bool,
    /// What it carries.
    #[schemars(with = "schema_types::QuantityName")]
    pub quantity: drivers::pdo::Quantity,
    /// SI units per increment.
    pub factor: f64,
    /// SI units at raw 0.
    #[serde(default)]
    pub offset: f64,
}

impl RawVendorObject {
    fn object(&self) -> drivers::pdo::VendorObject {
        drivers::pdo::VendorObject {
            index: self.index,
            sub: self.sub,
            bits: self.bits,
            signed: self.signed,
            quantity: self.quantity,
            factor: self.factor,
            offset: self.offset,
        }
    }

    fn validate(&self, path: &FieldPath, c: &mut Checker) {
        c.rule(
            path.key("bits"),
            matches!(self.bits, 8 | 16 | 24 | 32),
            || format!("{}: 8, 16, 24 or 32", self.bits),
        );
        c.rule(
            path.key("factor"),
            self.factor.is_finite() && self.factor != 0.0 && self.factor.abs() < 1e12,
            || format!("{} is not a usable factor", located::num(self.factor)),
        );
        c.rule(
            path.key("offset"),
            self.offset.is_finite() && self.offset.abs() < 1e12,
            || format!("{} is not a finite offset", located::num(self.offset)),
        );
    }
}

impl Default for PdoConfig {
    fn default() -> Self {
        Self {
            layout: drivers::pdo::Preset::Hivc,
            tpdo: Default::default(),
            vendor: Default::default(),
            valve_rpdo: RpdoTiming::Sync,
        }
    }
}

impl PdoConfig {
    /// Device `d`'s mapping, or why it cannot be used.
    pub fn layout_for(&self, d: Device) -> Result<drivers::pdo::PdoLayout, String> {
        use drivers::pdo::{Kind, MappedObject, PdoLayout};
        let k = Kind::of(d);
        let Some(list) = self.tpdo.get(d.name()) else {
            return Ok(PdoLayout::preset(self.layout, k));
        };
        let mut objects = Vec::with_capacity(list.len());
        for e in list {
            objects.push(MappedObject::parse(e).ok_or_else(|| {
                format!("`{e}` is not a mapping entry (IIII:SS/BITS, e.g. \"9130:01/32\")")
            })?);
        }
        let vendor: Vec<_> = self
            .vendor
            .get(d.name())
            .map_or(&[][..], |v| v.as_slice())
            .iter()
            .map(RawVendorObject::object)
            .collect();
        PdoLayout::build_with(k, &objects, &vendor, true).map_err(|e| e.to_string())
    }
}

impl Default for DevicesConfig {
    fn default() -> Self {
        Self {
            eds: Default::default(),
            serial: Default::default(),
            check_identity: true,
            sdo_timeout_s: 0.1,
            sdo_retries: 2,
            boot_timeout_s: 2.0,
            boot_resets: 2,
            configure: true,
            per_node: Default::default(),
            sdo: Default::default(),
            valve_control_mode: 2,
            emcy: Default::default(),
        }
    }
}

impl DevicesConfig {
    /// Device `d`'s SDO answer timeout (s).
    pub fn sdo_timeout_for(&self, d: Device) -> f64 {
        self.per_node
            .get(d.name())
            .and_then(|n| n.sdo_timeout_s)
            .unwrap_or(self.sdo_timeout_s)
    }

    /// Device `d`'s boot-up timeout (s).
    pub fn boot_timeout_for(&self, d: Device) -> f64 {
        self.per_node
            .get(d.name())
            .and_then(|n| n.boot_timeout_s)
            .unwrap_or(self.boot_timeout_s)
    }

    /// Device `d`'s EMCY policy.
    pub fn emcy_for(&self, d: Device) -> boot::EmcyPolicy {
        self.emcy.get(d.name()).cloned().unwrap_or_default()
    }

    /// The EDS file the bench names for device `d` (relative to the bench file's folder);
    /// none: the shipped description of its emulated device, built in.
    pub fn eds_for(&self, d: drivers::nodes::Device) -> Option<std::path::PathBuf> {
        self.eds.get(d.name()).cloned()
    }
}

/// `bench.toml` as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawBench {
    pub bus: BusConfig,
    #[schemars(with = "schema_types::NodeIdsSchema")]
    pub nodes: NodeIds,
    #[serde(rename = "loop")]
    pub loop_: LoopConfig,
    pub timeouts: Timeouts,
    pub force_loop: ForceLoopConfig,
    pub disturbance_loop: DisturbanceLoopConfig,
    pub plant_constants: PlantConstants,
    pub gcf1: Gcf1Config,
    pub gcf2: Gcf2Config,
    pub gcf3: Gcf3Config,
    pub cross_ff: CrossFfConfig,
    #[serde(default)]
    pub own_ff: OwnFfConfig,
    pub sequence: SequenceConfig,
    pub limits: RawLimits,
    #[serde(default)]
    pub caps: Caps,
    #[serde(default)]
    pub devices: DevicesConfig,
    #[serde(default)]
    pub pdo: PdoConfig,
    #[serde(default)]
    pub tare: TareConfig,
}

/// The shipped `bench-profiles/bench.toml`.
pub const DEFAULT_BENCH_TOML: &str = include_str!("../../bench-profiles/bench.toml");

/// What the controllers read of the bench: the loop period, both loops' gains, every
/// compensator's settings and the plant constants (a copy, made once before a run).
#[derive(Debug, Clone, PartialEq)]
pub struct ControlConfig {
    pub period_s: f64,
    pub force_loop: ForceLoopConfig,
    pub disturbance_loop: DisturbanceLoopConfig,
    pub plant: PlantConstants,
    pub gcf1: Gcf1Config,
    pub gcf2: Gcf2Config,
    pub gcf3: Gcf3Config,
    pub cross_ff: CrossFfConfig,
    pub own_ff: OwnFfConfig,
}

/// A validated bench configuration. It can only be made by `validate`, and only read.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchConfig {
    raw: RawBench,
    /// The folder of the bench file (paths inside it are relative to it).
    #[serde(skip)]
    dir: std::path::PathBuf,
    limits: Limits,
    #[serde(skip)]
    tpdo_layouts: PerDevice<drivers::pdo::PdoLayout>,
    /// Each device's `devices.sdo` writes, validated.
    #[serde(skip)]
    sdo_writes: PerDevice<Vec<boot::ConfiguredWrite>>,
    #[serde(skip)]
    warnings: Vec<String>,
}

impl RawBench {
    /// The shipped bench configuration, raw (to edit before validating).
    pub fn shipped() -> Self {
        toml::from_str(DEFAULT_BENCH_TOML).expect("the shipped bench.toml parses")
    }

    /// Validates into a `BenchConfig`; every error names its field.
    pub fn validate(self) -> Result<BenchConfig, Vec<located::FieldError>> {
        let mut c = Checker::default();
        self.check_bus(&mut c);
        self.check_loop(&mut c);
        self.check_timeouts(&mut c);
        self.check_gains(&mut c);
        self.check_sequence(&mut c);
        let limits = limits::bench_limits(&self.limits, &"limits".into(), &mut c);
        self.check_limits(&limits, &mut c);
        self.check_busload(&mut c);
        let tpdo_layouts = PerDevice::from_fn(|d| match self.pdo.layout_for(d) {
            Ok(l) => l,
            Err(e) => {
                c.rule(format!("pdo.tpdo.{}", d.name()).as_str(), false, || e);
                drivers::pdo::PdoLayout::hivc(d)
            }
        });
        let echo = tpdo_layouts.iter().any(|l| l.has_sync_echo());
        c.rule("bus.sync_counter", self.bus.sync_counter > 0 || !echo, || {
            "0 (no SYNC counter), but a TPDO layout echoes the SYNC counter (`pdo.layout = \"hivc\"`): set a counter (240) or use the `cia` layout".into()
        });
        let sdo_writes = self.check_sdo_writes(&mut c);
        let warnings = std::mem::take(&mut c.warnings);
        c.finish(BenchConfig {
            dir: std::path::PathBuf::new(),
            raw: self,
            limits,
            tpdo_layouts,
            sdo_writes,
            warnings,
        })
    }

    fn check_bus(&self, c: &mut Checker) {
        let b = &self.bus;
        c.rule(
            "bus.interfaces",
            (1..=2).contains(&b.interfaces.len()),
            || {
                format!(
                    "needs one or two interfaces (\"sim\" or SocketCAN names), got {}",
                    b.interfaces.len()
                )
            },
        );
        let sim = b.interfaces.iter().any(|i| i == "sim");
        c.rule("bus.interfaces", !sim || b.interfaces.len() == 1, || {
            "\"sim\" (the in-process emulator) cannot be combined with other interfaces".into()
        });
        for (i, name) in b.interfaces.iter().enumerate() {
            let ok = !name.is_empty()
                && name.len() < 16
                && name
                    .chars()
                    .all(|ch| ch.is_ascii_alphanumeric() || "._-".contains(ch));
            c.rule(FieldPath::from("bus.interfaces").index(i), ok, || {
                format!("`{name}` is not an interface name (1-15 of A-Z a-z 0-9 . _ -)")
            });
        }
        c.range("bus.bitrate_bps", b.bitrate_bps, 10e3, 1e6);
        c.rule(
            "bus.sync_counter",
            b.sync_counter == 0 || (2..=240).contains(&b.sync_counter),
            || {
                format!(
                    "{}: 0 (no counter) or 2..=240 (CiA 301 0x1019)",
                    b.sync_counter
                )
            },
        );
        if let Some(d) = b.data_bitrate_bps {
            c.rule("bus.data_bitrate_bps", b.fd, || {
                "a data bit rate needs `fd = true`".into()
            });
            c.range("bus.data_bitrate_bps", d, b.bitrate_bps.max(10e3), 8e6);
        }
        for d in Device::ALL {
            c.rule(
                FieldPath::from("bus.map").key(d.name()),
                b.map.of(d) <= 1,
                || format!("bus index {} is not 0 or 1", b.map.of(d)),
            );
        }
        if let Err(e) = self.nodes.validate() {
            c.rule("nodes", false, || e.to_string());
        }
    }

    fn check_loop(&self, c: &mut Checker) {
        let l = &self.loop_;
        c.range("loop.rate_hz", l.rate_hz, 10.0, 10_000.0);
        c.range(
            "loop.rx_deadline_fraction",
            l.rx_deadline_fraction,
            0.05,
            0.95,
        );
        c.int("loop.priority", l.priority, 1, 99);
        c.int("loop.cpu", l.cpu, -1, 1023);
        c.range(
            "loop.lockstep_rx_timeout_s",
            l.lockstep_rx_timeout_s,
            1e-3,
            60.0,
        );
    }

    fn check_timeouts(&self, c: &mut Checker) {
        let t = &self.timeouts;
        let period = 1.0 / self.loop_.rate_hz;
        c.range(
            "timeouts.heartbeat_period_s",
            t.heartbeat_period_s,
            period,
            10.0,
        );
        c.range(
            "timeouts.device_heartbeat_period_s",
            t.device_heartbeat_period_s,
            period,
            10.0,
        );
        c.range(
            "timeouts.heartbeat_timeout_s",
            t.heartbeat_timeout_s,
            period,
            60.0,
        );
        // the devices hold both times in whole milliseconds (0x1017, 0x1016:1), and 0 ms
        // there means no heartbeat at all, or a valve that no longer watches the controller
        for (path, v) in [
            (
                "timeouts.device_heartbeat_period_s",
                t.device_heartbeat_period_s,
            ),
            ("timeouts.heartbeat_timeout_s", t.heartbeat_timeout_s),
        ] {
            c.rule(path, (v * 1e3).round() >= 1.0, || {
                format!(
                    "{v} s is 0 ms in the devices' heartbeat objects (whole ms): at least 0.001 s"
                )
            });
        }
        let longest = t.heartbeat_period_s.max(t.device_heartbeat_period_s);
        c.rule(
            "timeouts.heartbeat_timeout_s",
            t.heartbeat_timeout_s >= 1.5 * longest,
            || {
                format!(
                    "{} s must be at least 1.5 heartbeat periods ({} s), or every heartbeat looks lost",
                    t.heartbeat_timeout_s,
                    1.5 * longest
                )
            },
        );
        c.range(
            "timeouts.startup_timeout_s",
            t.startup_timeout_s,
            0.01,
            600.0,
        );
        c.int("timeouts.tpdo_stale_cycles", t.tpdo_stale_cycles, 1, 10_000);
        c.int("timeouts.overrun_burst", t.overrun_burst, 0, 64);
        c.int("timeouts.stuck_cycles", t.stuck_cycles, 2, 1_000_000);
        c.range("timeouts.hold_release_s", t.hold_release_s, 0.0, 3600.0);
        c.range("timeouts.max_hold_s", t.max_hold_s, period, 3600.0);
        c.rule(
            "timeouts.max_hold_s",
            t.max_hold_s > t.hold_release_s,
            || {
                format!(
                    "{} s must be longer than hold_release_s ({} s), or no hold can ever release",
                    t.max_hold_s, t.hold_release_s
                )
            },
        );
    }

    fn check_gains(&self, c: &mut Checker) {
        let f = &self.force_loop;
        c.positive("force_loop.k_f_v_per_n", f.k_f_v_per_n, 1.0);
        c.positive("force_loop.kp", f.kp, 100.0);
        c.range("force_loop.ki", f.ki, 0.0, 1e4);
        c.range("force_loop.kd", f.kd, 0.0, 1.0);
        c.range(
            "force_loop.derivative_filter_s",
            f.derivative_filter_s,
            0.0,
            1.0,
        );
        c.positive("force_loop.output_limit_v", f.output_limit_v, 10.0);
        c.range("force_loop.leakage_ff", f.leakage_ff, 0.0, 1.5);
        let d = &self.disturbance_loop;
        c.positive("disturbance_loop.kp_v_per_m", d.kp_v_per_m, 1e5);
        c.range("disturbance_loop.ki_v_per_m_s", d.ki_v_per_m_s, 0.0, 1e6);
        c.range("disturbance_loop.velocity_ff", d.velocity_ff, 0.0, 2.0);
        c.positive("disturbance_loop.output_limit_v", d.output_limit_v, 10.0);
        let k = &self.plant_constants;
        c.positive("plant_constants.a_p_m2", k.a_p_m2, 1.0);
        c.positive("plant_constants.k_sv_m_per_v", k.k_sv_m_per_v, 1.0);
        c.positive("plant_constants.k_d", k.k_d, 1.0);
        c.positive("plant_constants.p_s_pa", k.p_s_pa, 1e9);
        c.range("plant_constants.p_0_pa", k.p_0_pa, 0.0, 1e9);
        c.rule("plant_constants.p_0_pa", k.p_0_pa < k.p_s_pa, || {
            format!("{} Pa must be below p_s_pa ({} Pa)", k.p_0_pa, k.p_s_pa)
        });
        c.positive("plant_constants.omega_rad_s", k.omega_rad_s, 1e6);
        c.positive("plant_constants.zeta", k.zeta, 10.0);
        c.range("plant_constants.c_ip_m3_s_pa", k.c_ip_m3_s_pa, 0.0, 1e-11);
        let g1 = &self.gcf1;
        c.int("gcf1.filter_order", g1.filter_order, 1, 8);
        c.positive("gcf1.cutoff_hz", g1.cutoff_hz, 0.25 * self.loop_.rate_hz);
        c.range("gcf1.flow_constant", g1.flow_constant, 0.25, 4.0);
        let g2 = &self.gcf2;
        c.range("gcf2.gamma", g2.gamma, 0.0, 1e20);
        c.range("gcf2.leakage_per_s", g2.leakage_per_s, 0.0, 1e3);
        c.range("gcf2.k_adapt_max_pa", g2.k_adapt_max_pa, 0.0, 1e9);
        c.range(
            "gcf2.k_adapt_initial_pa",
            g2.k_adapt_initial_pa,
            0.0,
            g2.k_adapt_max_pa.max(0.0),
        );
        let g3 = &self.gcf3;
        c.range("gcf3.gamma_p", g3.gamma_p, 0.0, 1e9);
        c.range("gcf3.gamma_i", g3.gamma_i, 0.0, 1e9);
        c.range("gcf3.gamma_d", g3.gamma_d, 0.0, 1e9);
        c.range("gcf3.leakage_per_s", g3.leakage_per_s, 0.0, 1e3);
        c.range("gcf3.max_gain_ratio", g3.max_gain_ratio, 1.0, 10.0);
        c.range("gcf3.dead_zone_sigmas", g3.dead_zone_sigmas, 0.0, 20.0);
        c.range("gcf2.dead_zone_sigmas", g2.dead_zone_sigmas, 0.0, 20.0);
        c.range("cross_ff.gain", self.cross_ff.gain, 0.0, 2.0);
        self.check_own_ff(c);
    }

    fn check_own_ff(&self, c: &mut Checker) {
        let o = &self.own_ff;
        c.int("own_ff.filter_order", o.filter_order, 1, 8);
        c.positive("own_ff.cutoff_hz", o.cutoff_hz, 0.25 * self.loop_.rate_hz);
        c.range("own_ff.flow_constant", o.flow_constant, 0.25, 4.0);
        c.range("own_ff.gain", o.gain, 0.0, 1.5);
        c.range("own_ff.lead_s", o.lead_s, 0.0, 0.05);
        c.range("own_ff.impact_gain", o.impact_gain, 0.0, 1.0);
        c.positive("own_ff.impact_rate_n_s", o.impact_rate_n_s, 1e9);
        c.range(
            "own_ff.impact_noise_sigmas",
            o.impact_noise_sigmas,
            0.0,
            50.0,
        );
        let period = 1.0 / self.loop_.rate_hz;
        c.range(
            "own_ff.impact_noise_window_s",
            o.impact_noise_window_s,
            10.0 * period,
            100.0,
        );
        c.range(
            "own_ff.impact_refractory_s",
            o.impact_refractory_s,
            0.0,
            10.0,
        );
    }

    fn check_sequence(&self, c: &mut Checker) {
        let s = &self.sequence;
        let period = 1.0 / self.loop_.rate_hz;
        c.range("sequence.ramp_s", s.ramp_s, 0.0, 60.0);
        c.range("sequence.taper_s", s.taper_s, period, 10.0);
        c.range(
            "sequence.enable_timeout_s",
            s.enable_timeout_s,
            period,
            60.0,
        );
        c.positive("sequence.rest_force_max_n", s.rest_force_max_n, 1e5);
        c.positive("sequence.rest_position_max_m", s.rest_position_max_m, 1.0);
        c.positive("caps.max_run_s", self.caps.max_run_s, 1e7);
        c.int("caps.max_runs", self.caps.max_runs, 1, 10_000_000);
        let dv = &self.devices;
        c.range("devices.sdo_timeout_s", dv.sdo_timeout_s, 0.001, 60.0);
        c.int("devices.sdo_retries", dv.sdo_retries, 0, 100);
        let names = drivers::nodes::Device::ALL.map(drivers::nodes::Device::name);
        c.range("devices.boot_timeout_s", dv.boot_timeout_s, 0.01, 600.0);
        c.range("tare.force_offset_n", self.tare.force_offset_n, -2e4, 2e4);
        let sign = self.tare.force_sign;
        c.rule("tare.force_sign", sign == 1.0 || sign == -1.0, || {
            format!("{sign}: the sign is 1 or -1")
        });
        c.int("devices.boot_resets", dv.boot_resets, 0, 100);
        for (k, n) in &dv.per_node {
            if let Some(t) = n.sdo_timeout_s {
                c.range(
                    format!("devices.per_node.{k}.sdo_timeout_s").as_str(),
                    t,
                    0.001,
                    60.0,
                );
            }
            if let Some(t) = n.boot_timeout_s {
                c.range(
                    format!("devices.per_node.{k}.boot_timeout_s").as_str(),
                    t,
                    0.01,
                    600.0,
                );
            }
        }
        for k in self.pdo.tpdo.keys().chain(self.pdo.vendor.keys()) {
            c.rule("pdo", names.contains(&k.as_str()), || {
                format!("`{k}` is not a device (devices are: {})", names.join(", "))
            });
        }
        for (k, list) in &self.pdo.vendor {
            for (i, v) in list.iter().enumerate() {
                v.validate(&FieldPath::from("pdo.vendor").key(k).index(i), c);
            }
        }
        if self.pdo.valve_rpdo == RpdoTiming::OnReceipt {
            let latest_s = self
                .command_arrival_s(self.bus_count())
                .into_iter()
                .fold(0.0, f64::max);
            let period_s = 1.0 / self.loop_.rate_hz;
            c.rule("pdo.valve_rpdo", latest_s < 0.9 * period_s, || {
                format!(
                    "`on_receipt`: the last valve command arrives {:.0} us after SYNC at worst, beyond 90 % of the {:.0} us period (the next cycle's TPDOs would meet it): put the valves on two buses, raise the bit rate or the period, or use `sync`",
                    latest_s * 1e6,
                    period_s * 1e6
                )
            });
        }
        for k in dv
            .eds
            .keys()
            .chain(dv.serial.keys())
            .chain(dv.per_node.keys())
        {
            c.rule("devices", names.contains(&k.as_str()), || {
                format!("`{k}` is not a device (devices are: {})", names.join(", "))
            });
        }
    }

    /// The `devices.sdo` lists as bytes, the `devices.emcy` policies and the valves'
    /// control mode checked.
    fn check_sdo_writes(&self, c: &mut Checker) -> PerDevice<Vec<boot::ConfiguredWrite>> {
        let dv = &self.devices;
        let names = Device::ALL.map(Device::name);
        for k in dv.sdo.keys().chain(dv.emcy.keys()) {
            c.rule("devices", names.contains(&k.as_str()), || {
                format!("`{k}` is not a device (devices are: {})", names.join(", "))
            });
        }
        for (k, p) in &dv.emcy {
            p.validate(&FieldPath::from("devices.emcy").key(k), c);
        }
        c.int(
            "devices.valve_control_mode",
            dv.valve_control_mode,
            -128,
            127,
        );
        PerDevice::from_fn(|d| {
            let list = dv.sdo.get(d.name()).map_or(&[][..], |v| v.as_slice());
            c.rule(
                FieldPath::from("devices.sdo").key(d.name()),
                list.len() <= 64,
                || format!("{} writes: at most 64", list.len()),
            );
            list.iter()
                .enumerate()
                .filter_map(|(i, w)| {
                    w.validate(&FieldPath::from("devices.sdo").key(d.name()).index(i), c)
                })
                .collect()
        })
    }

    fn check_limits(&self, l: &Limits, c: &mut Checker) {
        let k = &self.plant_constants;
        let s = l.supply_pressure_min_pa.bound;
        c.rule("limits.supply_pressure_min_pa.min", s < k.p_s_pa, || {
            format!(
                "{s} Pa is not below the nominal supply ({} Pa): every run would stop",
                k.p_s_pa
            )
        });
        c.rule("limits.supply_pressure_min_pa.min", s > k.p_0_pa, || {
            format!(
                "{s} Pa is not above the return pressure ({} Pa): a pump that is off would pass",
                k.p_0_pa
            )
        });
    }

    fn check_busload(&self, c: &mut Checker) {
        if !c.ok() {
            return;
        }
        for (b, load) in self.bus_load_pct().iter().enumerate() {
            c.rule("bus.map", *load <= 100.0, || {
                format!(
                    "the CAN map loads bus {b} to {load:.0} % at {} Hz; lower loop.rate_hz or spread the devices over two buses",
                    self.loop_.rate_hz
                )
            });
            if *load > 60.0 && *load <= 100.0 {
                c.warnings.push(format!(
                    "the CAN map loads bus {b} to {load:.0} % at {} Hz (more than 60 %: frames may be late under errors)",
                    self.loop_.rate_hz
                ));
            }
        }
    }

    /// Buses in use: the in-process emulator follows the map (one or two in-memory buses).
    pub fn bus_count(&self) -> usize {
        if self.bus.interfaces.first().is_some_and(|i| i == "sim") {
            self.bus.map.bus_count().min(2)
        } else {
            self.bus.interfaces.len().clamp(1, 2)
        }
    }

    /// When after the SYNC each valve's command (tested, disturbance) arrives on `buses`
    /// buses, sent as soon as the cycle's TPDOs are in (`drivers::busload::command_arrival_s`
    /// with `CONTROLLER_TURNAROUND_S`).
    pub fn command_arrival_s(&self, buses: usize) -> [f64; 2] {
        drivers::busload::command_arrival_s(
            &self.bus.map.fit(buses),
            self.bus.bitrate_bps,
            self.bus
                .fd
                .then(|| self.bus.data_bitrate_bps.unwrap_or(5e6)),
            CONTROLLER_TURNAROUND_S,
        )
    }

    /// Worst-case load of each bus in use (percent) at the loop rate.
    pub fn bus_load_pct(&self) -> Vec<f64> {
        let map = self.bus.map.fit(self.bus_count());
        let frames = busload::bench_frames(
            &map,
            self.loop_.rate_hz,
            1.0 / self
                .timeouts
                .heartbeat_period_s
                .min(self.timeouts.device_heartbeat_period_s),
        );
        if self.bus.fd {
            busload::fd_load_pct(
                &frames,
                self.bus.bitrate_bps,
                self.bus.data_bitrate_bps.unwrap_or(5e6),
            )
        } else {
            busload::classic_load_pct(&frames, self.bus.bitrate_bps)
        }
    }
}

impl BenchConfig {
    /// Parses and validates `text` (read from `file`); errors are placed at line and column.
    pub fn parse(text: &str, file: &Path) -> Result<Self, ConfigErrors> {
        Self::parse_edited(text, file, |_| {})
    }

    /// `parse` with an edit of the raw form before validation (a command-line override such
    /// as `--bus`); an error in an edited field points at the field's line in the file.
    pub fn parse_edited(
        text: &str,
        file: &Path,
        edit: impl FnOnce(&mut RawBench),
    ) -> Result<Self, ConfigErrors> {
        let mut cfg = located::from_toml_checked(
            file,
            text,
            Some(DEFAULT_BENCH_TOML),
            |mut raw: RawBench| {
                edit(&mut raw);
                raw.validate()
            },
        )?;
        cfg.dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(cfg)
    }

    /// Reads, parses and validates `file`.
    pub fn load(file: &Path) -> Result<Self, ConfigErrors> {
        let text = located::read_text(file)?;
        Self::parse(&text, file)
    }

    /// The shipped configuration, validated.
    pub fn shipped() -> Self {
        RawBench::shipped()
            .validate()
            .expect("the shipped bench.toml is valid")
    }

    /// The raw form, to change and validate again.
    pub fn raw(&self) -> &RawBench {
        &self.raw
    }

    /// Things that are allowed but worth saying (bus load above 60 %).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    pub fn bus(&self) -> &BusConfig {
        &self.raw.bus
    }
    pub fn nodes(&self) -> NodeIds {
        self.raw.nodes
    }
    pub fn loop_(&self) -> &LoopConfig {
        &self.raw.loop_
    }
    pub fn timeouts(&self) -> &Timeouts {
        &self.raw.timeouts
    }
    pub fn force_loop(&self) -> &ForceLoopConfig {
        &self.raw.force_loop
    }
    pub fn disturbance_loop(&self) -> &DisturbanceLoopConfig {
        &self.raw.disturbance_loop
    }
    pub fn plant_constants(&self) -> &PlantConstants {
        &self.raw.plant_constants
    }
    pub fn gcf1(&self) -> &Gcf1Config {
        &self.raw.gcf1
    }
    pub fn gcf2(&self) -> &Gcf2Config {
        &self.raw.gcf2
    }
    pub fn gcf3(&self) -> &Gcf3Config {
        &self.raw.gcf3
    }
    pub fn cross_ff(&self) -> &CrossFfConfig {
        &self.raw.cross_ff
    }

    pub fn own_ff(&self) -> &OwnFfConfig {
        &self.raw.own_ff
    }
    pub fn sequence(&self) -> &SequenceConfig {
        &self.raw.sequence
    }
    pub fn caps(&self) -> &Caps {
        &self.raw.caps
    }
    pub fn devices(&self) -> &DevicesConfig {
        &self.raw.devices
    }
    /// The folder of the bench file (empty: the working folder).
    pub fn dir(&self) -> &Path {
        &self.dir
    }
    pub fn tare(&self) -> &TareConfig {
        &self.raw.tare
    }
    /// Each device's TPDO layout (validated), in `Device::ALL` order.
    /// Device `d`'s `devices.sdo` writes, in order.
    pub fn sdo_writes(&self, d: Device) -> &[boot::ConfiguredWrite] {
        &self.sdo_writes[d]
    }

    pub fn tpdo_layouts(&self) -> PerDevice<drivers::pdo::PdoLayout> {
        self.tpdo_layouts
    }
    /// The bench's own limits (before a profile narrows them).
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// The loop period.
    pub fn period_s(&self) -> f64 {
        1.0 / self.raw.loop_.rate_hz
    }

    /// The controllers' part of the bench.
    pub fn control(&self) -> ControlConfig {
        let r = &self.raw;
        ControlConfig {
            period_s: self.period_s(),
            force_loop: r.force_loop.clone(),
            disturbance_loop: r.disturbance_loop.clone(),
            plant: r.plant_constants,
            gcf1: r.gcf1.clone(),
            gcf2: r.gcf2.clone(),
            gcf3: r.gcf3.clone(),
            cross_ff: r.cross_ff.clone(),
            own_ff: r.own_ff.clone(),
        }
    }

    /// The in-process emulator instead of SocketCAN.
    pub fn is_sim(&self) -> bool {
        self.raw.bus.interfaces.first().is_some_and(|i| i == "sim")
    }

    /// Number of buses in use.
    pub fn bus_count(&self) -> usize {
        self.raw.bus_count()
    }

    /// The bus map folded onto the buses in use.
    pub fn bus_map(&self) -> BusMap {
        self.raw.bus.map.fit(self.bus_count())
    }

    /// When each valve's command arrives after SYNC on `buses` buses (`RawBench::command_arrival_s`).
    pub fn command_arrival_s(&self, buses: usize) -> [f64; 2] {
        self.raw.command_arrival_s(buses)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn errors_of(edit: impl FnOnce(&mut RawBench)) -> Vec<String> {
        let mut raw = RawBench::shipped();
        edit(&mut raw);
        raw.validate()
            .err()
            .unwrap_or_default()
            .iter()
            .map(|e| e.to_string())
            .collect()
    }

    #[test]
    fn the_shipped_bench_is_valid() {
        let b = BenchConfig::shipped();
        assert_eq!(b.loop_().rate_hz, 1000.0);
        assert!(b.is_sim());
        assert_eq!(b.bus_count(), 2);
        assert!(b.warnings().is_empty(), "{:?}", b.warnings());
    }

    #[test]
    fn inputs_that_used_to_panic_the_loop_are_refused() {
        let e = errors_of(|r| r.gcf3.max_gain_ratio = f64::NAN);
        assert_eq!(
            e,
            ["gcf3.max_gain_ratio: NaN is outside [1, 10] (a finite number is needed)"]
        );
        let e = errors_of(|r| r.gcf2.k_adapt_max_pa = -1.0);
        assert_eq!(e.len(), 1, "{e:?}");
        let e = errors_of(|r| r.plant_constants.p_0_pa = 2e7);
        assert_eq!(
            e[0],
            "plant_constants.p_0_pa: 20000000 Pa must be below p_s_pa (10000000 Pa)"
        );
        let e = errors_of(|r| r.bus.interfaces.clear());
        assert_eq!(
            e,
            ["bus.interfaces: needs one or two interfaces (\"sim\" or SocketCAN names), got 0"]
        );
        let e = errors_of(|r| r.loop_.rx_deadline_fraction = -0.5);
        assert_eq!(e.len(), 1);
        let e = errors_of(|r| r.force_loop.kd = -1.0);
        assert_eq!(e.len(), 1);
        let e = errors_of(|r| r.sequence.taper_s = f64::INFINITY);
        assert_eq!(e.len(), 1);
    }

    /// A heartbeat time that rounds to 0 ms in the devices would switch the heartbeat (or a
    /// valve's watch on the controller) off: refused, whatever the loop rate allows.
    #[test]
    fn heartbeat_times_below_one_millisecond_are_refused() {
        let e = errors_of(|r| {
            r.loop_.rate_hz = 5000.0;
            r.timeouts.heartbeat_period_s = 0.0003;
            r.timeouts.device_heartbeat_period_s = 0.0003;
            r.timeouts.heartbeat_timeout_s = 0.00045;
        });
        let has = |p: &str| e.iter().any(|m| m.starts_with(p) && m.contains("0 ms"));
        assert!(has("timeouts.device_heartbeat_period_s"), "{e:?}");
        assert!(has("timeouts.heartbeat_timeout_s"), "{e:?}");
    }

    #[test]
    fn a_map_that_overloads_a_bus_is_refused_and_a_busy_one_warned() {
        let e = errors_of(|r| {
            r.bus.interfaces = vec!["can0".into()];
            r.loop_.rate_hz = 1200.0;
        });
        assert_eq!(
            e,
            [
                "bus.map: the CAN map loads bus 0 to 111 % at 1200 Hz; lower loop.rate_hz or spread the devices over two buses"
            ]
        );
        // the whole map on one interface at 1 kHz: allowed, with a warning
        let mut raw = RawBench::shipped();
        raw.bus.interfaces = vec!["can0".into()];
        let b = raw.validate().unwrap();
        assert_eq!(b.warnings().len(), 1, "{:?}", b.warnings());
        assert_eq!(b.bus_load_pct_len(), 1);
    }

    impl BenchConfig {
        fn bus_load_pct_len(&self) -> usize {
            self.raw.bus_load_pct().len()
        }
    }

    /// On one classic bus at 1 Mbit/s the cycle's frames leave no room: the tested valve's
    /// command arrives 1000 us after SYNC at worst, the disturbance valve's 1095 us
    /// (drivers::busload's test works the bits out), past the period: refused with why; on
    /// the shipped two buses it arrives at 615 us and is taken.
    #[test]
    fn commands_on_receipt_must_arrive_inside_the_period() {
        assert!(DEFAULT_BENCH_TOML.contains("valve_rpdo = \"sync\""));
        let two =
            DEFAULT_BENCH_TOML.replacen("valve_rpdo = \"sync\"", "valve_rpdo = \"on_receipt\"", 1);
        let b = BenchConfig::parse(&two, Path::new("b.toml")).unwrap();
        assert_eq!(b.raw().pdo.valve_rpdo, RpdoTiming::OnReceipt);
        assert!((b.command_arrival_s(2)[0] - 615e-6).abs() < 1e-9);
        let one = two
            .replacen("valve_d = 1", "valve_d = 0", 1)
            .replacen("position_d = 1", "position_d = 0", 1)
            .replacen("supply = 1", "supply = 0", 1);
        let e = BenchConfig::parse(&one, Path::new("b.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("pdo.valve_rpdo") && e.contains("1095 us after SYNC"),
            "{e}"
        );
    }

    #[test]
    fn semantic_errors_name_their_line() {
        let text = DEFAULT_BENCH_TOML.replacen("max_gain_ratio = 1.1 ", "max_gain_ratio = 0.5 ", 1);
        let e = BenchConfig::parse(&text, Path::new("b.toml"))
            .unwrap_err()
            .to_string();
        let line = text
            .lines()
            .position(|l| l.starts_with("max_gain_ratio"))
            .unwrap()
            + 1;
        assert_eq!(
            e,
            format!(
                "b.toml:{line}:18: gcf3.max_gain_ratio: 0.5 is outside [1, 10] (a finite number is needed)"
            )
        );
    }
}
