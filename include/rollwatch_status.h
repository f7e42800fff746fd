/* rollwatch_status.h: the C layout of rollwatch's StabilityStatus, as published by
 * rollwatchd on the iceoryx2 service "rollwatch/status" (type name
 * "rollwatch.StabilityStatus.v6"). Kept in sync with crates/rollwatch-core/src/status.rs by
 * tests/it/c_header.rs, which compiles a C program against this header and compares
 * every offset and size with Rust's.
 *
 * Angles in degrees, NaN where unknown. frame_t_ns and publish_t_ns: ns since the Unix
 * epoch (wall clock, for logs). publish_mono_ns: CLOCK_MONOTONIC of the daemon's host.
 *
 * Before a client believes a sample it must check, as rollwatch's own clients do
 * (src/guard.rs, docs/daemon.md "Trust model"):
 *  1. Fresh: age = clock_gettime(CLOCK_MONOTONIC) - publish_mono_ns. Older than the
 *     client's stale limit (rollwatch uses 1000 ms), or negative by more than 1 ms
 *     (another clock: not this host's daemon), is not fresh: show FAULT. Never judge
 *     freshness with the wall clock (publish_t_ns): it can be stepped by hours.
 *  2. One publisher: the service must admit exactly one publisher (its static
 *     configuration, max_publishers == 1) and samples must not alternate between two
 *     publisher ids (the sample header's publisher id).
 *  3. Contiguous: sequence == previous sequence + 1 from the same publisher (the first
 *     sample after connecting, or from a new publisher, may be any); otherwise the
 *     sample is not believed (a gap), the next contiguous one is.
 *  4. version == ROLLWATCH_STATUS_VERSION.
 * Then: OK only for level ROLLWATCH_OK; FAULT and SETTLING are shown as such. */
#ifndef ROLLWATCH_STATUS_H
#define ROLLWATCH_STATUS_H

#include <stdint.h>

#define ROLLWATCH_STATUS_VERSION 6u
#define ROLLWATCH_STATUS_TYPE_NAME "rollwatch.StabilityStatus.v6"
#define ROLLWATCH_STALE_NS 1000000000LL
#define ROLLWATCH_FUTURE_TOLERANCE_NS 1000000LL

/* A client shows OK only for ROLLWATCH_OK. FAULT and SETTLING carry no slope (NaN):
 * FAULT, a source was lost or the bus is down; SETTLING (v5), the attitude is not known
 * yet (start-up, a restart, the IMU back after a gap): show "settling", never OK. Any
 * other number: treat it as FAULT. */
enum rollwatch_level {
    ROLLWATCH_OK = 0,
    ROLLWATCH_CAUTION = 1,
    ROLLWATCH_WARNING = 2,
    ROLLWATCH_DANGER = 3,
    ROLLWATCH_FAULT = 4,
    ROLLWATCH_SETTLING = 5
};

/* flags: estimator bits 0..15, daemon bits 16.. A sensor's "no data" flag is set only
 * when the configuration has that sensor. */
#define ROLLWATCH_STALE_INCLINATION (1u << 0)
#define ROLLWATCH_STALE_IMU         (1u << 1)
#define ROLLWATCH_NO_TERRAIN        (1u << 2)
#define ROLLWATCH_NO_HEADING        (1u << 3)
#define ROLLWATCH_NO_SPEED          (1u << 4)
#define ROLLWATCH_NO_YAW_RATE       (1u << 5)
#define ROLLWATCH_DEGRADED          (1u << 6)
#define ROLLWATCH_SIGMA_UNDEFINED   (1u << 7)
#define ROLLWATCH_ACCEL_REJECTED    (1u << 8)
#define ROLLWATCH_HITCH_UNKNOWN     (1u << 9)
#define ROLLWATCH_FILL_UNKNOWN      (1u << 10)
#define ROLLWATCH_ATTITUDE_SETTLING (1u << 11)  /* v5: the attitude is not known yet */
#define ROLLWATCH_IMU_SLOPE         (1u << 12)  /* v5: the slope comes from the IMU */
#define ROLLWATCH_BUS_DOWN          (1u << 16)
#define ROLLWATCH_HEARTBEAT         (1u << 17)
#define ROLLWATCH_SENSOR_CONFLICT   (1u << 18)  /* v5: a second sender at a sensor's address */
#define ROLLWATCH_OVERTURNED        (1u << 19)  /* v6: the tractor has overturned (see alarm_state) */

/* alarm_state (v6): the overturn alarm's countdown. */
enum rollwatch_alarm_state {
    ROLLWATCH_ALARM_IDLE = 0,
    ROLLWATCH_ALARM_COUNTING = 1,  /* help is called in alarm_remaining_ms unless cancelled */
    ROLLWATCH_ALARM_RAISED = 2,
    ROLLWATCH_ALARM_CANCELLED = 3
};

typedef struct rollwatch_stability_status {
    uint32_t version;
    uint8_t level;          /* enum rollwatch_level */
    uint8_t model;          /* 'A', 'B', 'C', 'T' */
    uint8_t implement;      /* 0 = bare tractor, then [[implement]] order */
    uint8_t position_method; /* v6: NMEA 2000 129029 fix method of the newest position (0 no fix, 1 GNSS, 2 DGNSS, 4 RTK fixed, 5 RTK float, 6 dead reckoning ...); 15: none said */
    uint64_t sequence;
    int64_t frame_t_ns;
    int64_t publish_t_ns;
    int64_t publish_mono_ns; /* CLOCK_MONOTONIC at the send: judge freshness with this */
    double beta_deg;
    double sigma_deg;
    double beta_eff_deg;
    double sigma_eff_deg;
    double beta1_deg;
    double beta2_deg;
    double margin1_deg;
    double margin2_deg;
    double ratio;
    double time_to_limit_s;
    double heading_deg;
    double aspect_deg;
    double speed_mps;
    double yaw_rate_dps;
    uint32_t flags;
    uint32_t data_age_ms;   /* UINT32_MAX: no data */
    uint32_t unsafe_sectors[3]; /* bit k: turning k*5 deg clockwise is WARNING or worse */
    uint32_t implement_id;  /* v5: first 4 bytes (LE) of SHA-256 of the implement's name ("none": bare) */
    double hitch_pct;       /* 0 lowered .. 100 raised; NaN unknown (v3) */
    double fill_pct;        /* 0 empty .. 100 full; NaN unknown or no payload (v3) */
    double tyre_roll_deg;   /* body roll on the tyres taken out of the slope, right side down +; NaN not corrected (v4) */
    uint32_t daemon_pid;    /* v5: the publishing rollwatchd's pid ... */
    uint32_t position_age_ms; /* v6: since the newest position; UINT32_MAX: none received */
    uint64_t daemon_start_ticks; /* ... and its start, clock ticks since boot (/proc/PID/stat field 22) */
    double latitude_deg;    /* v6: newest position, WGS 84, north +; NaN none. Kept (older) when the fix is lost */
    double longitude_deg;   /* v6: east + */
    uint32_t alarm_remaining_ms; /* v6: until help is called (0 unless counting) */
    uint8_t alarm_state;    /* v6: enum rollwatch_alarm_state */
    uint8_t _pad3[3];
} rollwatch_stability_status;

#endif /* ROLLWATCH_STATUS_H */
