//! The file's spanned mirror: what serde reads, every value with its byte span, unknown
//! keys refused. Nothing is checked here.

use serde::Deserialize;
use toml::Spanned;

// ---------------------------------------------------------------------------------------
// Raw, spanned mirror of the file.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawConfig {
    pub(super) name: Option<Spanned<String>>,
    pub(super) model: Spanned<String>,
    pub(super) active_implement: Option<Spanned<String>>,
    pub(super) tractor: RawTractor,
    pub(super) tyres: Option<RawTyres>,
    pub(super) suspension: Option<RawSuspension>,
    #[serde(default)]
    pub(super) implement: Vec<Spanned<RawImplement>>,
    /// Implement files, relative to this file.
    #[serde(default)]
    pub(super) implement_files: Vec<Spanned<String>>,
    #[serde(default)]
    pub(super) sensor: Vec<Spanned<RawSensor>>,
    #[serde(default)]
    pub(super) can_layout: Vec<Spanned<RawLayout>>,
    pub(super) daemon: Option<Spanned<RawDaemon>>,
    pub(super) realtime: Option<Spanned<RawRealtime>>,
    pub(super) estimator: Option<RawEstimator>,
    pub(super) alarm: Option<Spanned<RawAlarm>>,
    pub(super) recorder: Option<Spanned<RawRecorder>>,
    pub(super) fleet: Option<Spanned<RawFleet>>,
}

/// A file with a client's settings only (no vehicle): what `rollwatch watch`, `status`,
/// `implement` and `rollwatch-display` read of it.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawClientConfig {
    pub(super) daemon: Option<Spanned<RawDaemon>>,
    pub(super) realtime: Option<Spanned<RawRealtime>>,
    pub(super) alarm: Option<Spanned<RawAlarm>>,
    pub(super) recorder: Option<Spanned<RawRecorder>>,
    pub(super) fleet: Option<Spanned<RawFleet>>,
}

/// The top-level keys that describe a vehicle: a file with none of them is a client's.
pub(super) const VEHICLE_KEYS: [&str; 11] = [
    "name",
    "model",
    "active_implement",
    "tractor",
    "tyres",
    "suspension",
    "implement",
    "implement_files",
    "sensor",
    "can_layout",
    "estimator",
];

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFleet {
    pub(super) fleet: Spanned<String>,
    pub(super) tractor: Spanned<String>,
    pub(super) mode: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) endpoints: Vec<Spanned<String>>,
    pub(super) status_hz: Option<Spanned<f64>>,
    pub(super) tls_root_ca: Option<String>,
    pub(super) tls_cert: Option<String>,
    pub(super) tls_key: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRecorder {
    pub(super) enabled: Option<bool>,
    pub(super) dir: Option<String>,
    pub(super) pre_s: Option<Spanned<f64>>,
    pub(super) post_s: Option<Spanned<f64>>,
    pub(super) max_bytes: Option<Spanned<i64>>,
    pub(super) max_events: Option<Spanned<i64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawAlarm {
    pub(super) countdown_s: Option<Spanned<i64>>,
    pub(super) command: Option<Spanned<Vec<String>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEstimator {
    pub(super) tyre_roll_correction: Option<bool>,
    pub(super) tyre_stiffness_tolerance_pct: Option<Spanned<f64>>,
    pub(super) attitude_filter: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRealtime {
    pub(super) priority: Option<Spanned<i64>>,
    pub(super) cpu: Option<Spanned<i64>>,
    #[serde(default)]
    pub(super) mlockall: bool,
    #[serde(default)]
    pub(super) required: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDaemon {
    pub(super) interface: Option<String>,
    pub(super) heartbeat_ms: Option<Spanned<i64>>,
    pub(super) status_service: Option<String>,
    pub(super) envelope_service: Option<String>,
    pub(super) control_service: Option<String>,
    pub(super) iceoryx2_prefix: Option<String>,
    pub(super) iceoryx2_root_path: Option<String>,
    pub(super) cache_dir: Option<String>,
    pub(super) control_socket: Option<String>,
    pub(super) admin_group: Option<Spanned<String>>,
    pub(super) state_dir: Option<String>,
    pub(super) log_level: Option<String>,
    pub(super) accept_local_frames: Option<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSensor {
    pub(super) name: Option<Spanned<String>>,
    pub(super) role: Spanned<String>,
    pub(super) source_address: Spanned<i64>,
    pub(super) message: Spanned<String>,
    pub(super) axes: Option<Spanned<Vec<String>>>,
    pub(super) angle_convention: Option<Spanned<String>>,
    pub(super) mounting_rpy_deg: Option<Spanned<Vec<f64>>>,
    pub(super) inclination_reference: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLayout {
    pub(super) name: Spanned<String>,
    pub(super) pgn: Spanned<i64>,
    pub(super) signal: Vec<Spanned<RawSignal>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSignal {
    pub(super) quantity: Spanned<String>,
    pub(super) byte_offset: Spanned<i64>,
    #[serde(default)]
    pub(super) bit_offset: Option<Spanned<i64>>,
    pub(super) bit_length: Spanned<i64>,
    #[serde(default)]
    pub(super) signed: bool,
    pub(super) scale: Spanned<f64>,
    #[serde(default)]
    pub(super) offset: Option<Spanned<f64>>,
    pub(super) not_available: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTractor {
    pub(super) mass_kg: Spanned<f64>,
    pub(super) wheelbase_m: Spanned<f64>,
    pub(super) front_half_track_m: Spanned<f64>,
    pub(super) rear_half_track_m: Spanned<f64>,
    pub(super) cg_x_from_rear_axle_m: Spanned<f64>,
    pub(super) cg_y_m: Spanned<f64>,
    pub(super) cg_height_m: Spanned<f64>,
    pub(super) pivot_height_m: Spanned<f64>,
    pub(super) pivot_stop_deg: Spanned<f64>,
    pub(super) rear_roll_centre_height_m: Spanned<f64>,
    pub(super) front_tyre_width_m: Spanned<f64>,
    pub(super) rear_tyre_width_m: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTyres {
    pub(super) front_vertical_n_per_m: Spanned<f64>,
    pub(super) front_lateral_n_per_m: Spanned<f64>,
    pub(super) rear_vertical_n_per_m: Spanned<f64>,
    pub(super) rear_lateral_n_per_m: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSuspension {
    pub(super) front_half_track_m: Option<Spanned<f64>>,
    pub(super) roll_centre_height_m: Spanned<f64>,
    pub(super) tank_volume_m3: Spanned<f64>,
    pub(super) tank_precharge_pa: Spanned<f64>,
    pub(super) piston_area_m2: Spanned<f64>,
    pub(super) rod_area_m2: Spanned<f64>,
    pub(super) gas_exponent: Spanned<f64>,
    pub(super) actuator_lever_arm_m: Option<Spanned<f64>>,
    pub(super) heave: Option<Spanned<String>>,
    pub(super) roll_stop_deg: Option<Spanned<f64>>,
}

/// An `[[implement]]` table, or the whole of an implement file (`implement_files`).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawImplement {
    pub(super) name: Spanned<String>,
    pub(super) mass_kg: Spanned<f64>,
    pub(super) cg_x_from_rear_axle_m: Spanned<f64>,
    pub(super) cg_y_m: Spanned<f64>,
    pub(super) cg_height_m: Spanned<f64>,
    pub(super) hitch: Option<Spanned<String>>,
    pub(super) lift_m: Option<Spanned<f64>>,
    pub(super) lift_x_m: Option<Spanned<f64>>,
    pub(super) payload: Option<Spanned<RawPayload>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPayload {
    pub(super) capacity_kg: Spanned<f64>,
    pub(super) cg_x_from_rear_axle_m: Spanned<f64>,
    pub(super) cg_y_m: Spanned<f64>,
    pub(super) cg_height_m: Spanned<f64>,
}
