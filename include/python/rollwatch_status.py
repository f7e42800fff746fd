"""rollwatch's StabilityStatus for Python subscribers (official iceoryx2 bindings).

    pip install iceoryx2==0.10.0
    python3 rollwatch_status.py [--prefix PREFIX] [--root-path DIR] [--count N] [--stale-ms MS]

Prints one line per status published by rollwatchd on "rollwatch/status". The
structure mirrors crates/rollwatch-core/src/status.rs and include/rollwatch_status.h field by field.

A client believes a sample only after the checks rollwatch's own clients make
(src/guard.rs, docs/daemon.md "Trust model"): fresh on the monotonic clock (never the
wall clock, which can be stepped), from the one publisher the service admits, in an
unbroken sequence. A sample that fails is printed as FAULT with the reason, and while
nothing fresh arrives a FAULT line says for how long.
"""

import argparse
import ctypes
import os
import stat
import sys
import time

import iceoryx2 as iox2

# 4 FAULT: a source lost or the bus down; 5 SETTLING (v5): the attitude not known yet
# (start-up, a restart). Neither carries a slope; neither is OK. Any other number: FAULT.
LEVELS = ["OK", "CAUTION", "WARNING", "DANGER", "FAULT", "SETTLING"]
STATUS_VERSION = 6


def default_root_path():
    """Where rollwatch keeps iceoryx2's node and service files (rollwatchd computes the
    same, crates/rollwatch-ipc/src/root_path.rs): /run/rollwatch-iox if it is this user's
    (the systemd units'), else $XDG_RUNTIME_DIR/rollwatch-iox, else /tmp/rollwatch-iox-UID.
    Never iceoryx2's default /tmp/iceoryx2, which every local user can write."""
    uid = os.geteuid()
    try:
        st = os.lstat("/run/rollwatch-iox")
        if stat.S_ISDIR(st.st_mode) and st.st_uid == uid:
            return "/run/rollwatch-iox/"
    except OSError:
        pass
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    if xdg and os.path.isabs(xdg):
        try:
            if os.lstat(xdg).st_uid == uid:
                return xdg.rstrip("/") + "/rollwatch-iox/"
        except OSError:
            pass
    return f"/tmp/rollwatch-iox-{uid}/"


def rollwatch_config(prefix=None, root_path=None):
    """The iceoryx2 configuration rollwatch's programs share: iceoryx2's defaults, the
    [daemon] iceoryx2_prefix and the root path."""
    config = iox2.config.default()
    if prefix:
        config.global_cfg.prefix = iox2.FileName.new(prefix)
    config.global_cfg.root_path = iox2.Path.new(root_path or default_root_path())
    return config


def level_name(level):
    """The level's name; a number this client does not know is FAULT."""
    return LEVELS[level] if level < len(LEVELS) else "FAULT"

# Flag bits (a sensor's "no data" flag only where the configuration has that sensor).
STALE_INCLINATION = 1 << 0
STALE_IMU = 1 << 1
NO_TERRAIN = 1 << 2
NO_HEADING = 1 << 3
NO_SPEED = 1 << 4
NO_YAW_RATE = 1 << 5
DEGRADED = 1 << 6
SIGMA_UNDEFINED = 1 << 7
ACCEL_REJECTED = 1 << 8
HITCH_UNKNOWN = 1 << 9
FILL_UNKNOWN = 1 << 10
ATTITUDE_SETTLING = 1 << 11
IMU_SLOPE = 1 << 12
BUS_DOWN = 1 << 16
HEARTBEAT = 1 << 17
SENSOR_CONFLICT = 1 << 18
OVERTURNED = 1 << 19
# alarm_state (v6)
ALARM_IDLE, ALARM_COUNTING, ALARM_RAISED, ALARM_CANCELLED = 0, 1, 2, 3
# The daemon stamps before it sends, the client reads after it receives: on one host the
# age is never negative beyond the clocks' granularity.
FUTURE_TOLERANCE_NS = 1_000_000


class StabilityStatus(ctypes.Structure):
    """The C layout of rollwatch.StabilityStatus.v6 (240 bytes)."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("level", ctypes.c_uint8),
        ("model", ctypes.c_uint8),
        ("implement", ctypes.c_uint8),
        ("position_method", ctypes.c_uint8),
        ("sequence", ctypes.c_uint64),
        ("frame_t_ns", ctypes.c_int64),
        ("publish_t_ns", ctypes.c_int64),
        ("publish_mono_ns", ctypes.c_int64),
        ("beta_deg", ctypes.c_double),
        ("sigma_deg", ctypes.c_double),
        ("beta_eff_deg", ctypes.c_double),
        ("sigma_eff_deg", ctypes.c_double),
        ("beta1_deg", ctypes.c_double),
        ("beta2_deg", ctypes.c_double),
        ("margin1_deg", ctypes.c_double),
        ("margin2_deg", ctypes.c_double),
        ("ratio", ctypes.c_double),
        ("time_to_limit_s", ctypes.c_double),
        ("heading_deg", ctypes.c_double),
        ("aspect_deg", ctypes.c_double),
        ("speed_mps", ctypes.c_double),
        ("yaw_rate_dps", ctypes.c_double),
        ("flags", ctypes.c_uint32),
        ("data_age_ms", ctypes.c_uint32),
        ("unsafe_sectors", ctypes.c_uint32 * 3),
        ("implement_id", ctypes.c_uint32),
        ("hitch_pct", ctypes.c_double),
        ("fill_pct", ctypes.c_double),
        ("tyre_roll_deg", ctypes.c_double),
        ("daemon_pid", ctypes.c_uint32),
        ("position_age_ms", ctypes.c_uint32),
        ("daemon_start_ticks", ctypes.c_uint64),
        ("latitude_deg", ctypes.c_double),
        ("longitude_deg", ctypes.c_double),
        ("alarm_remaining_ms", ctypes.c_uint32),
        ("alarm_state", ctypes.c_uint8),
        ("_pad3", ctypes.c_uint8 * 3),
    ]

    @staticmethod
    def type_name() -> str:
        return "rollwatch.StabilityStatus.v6"


def names_rollwatchd(s: StabilityStatus) -> bool:
    """The process the sample names is rollwatchd, started when the sample says. (The Rust
    clients also check that it is the service's one publisher; the Python bindings do not
    show a publisher's process, so this is the weaker check: a foreign publisher must
    name a running rollwatchd and its start time to pass.)"""
    pid = s.daemon_pid
    try:
        exe = os.readlink(f"/proc/{pid}/exe")
        with open(f"/proc/{pid}/stat") as f:
            stat = f.read()
        start = int(stat[stat.rfind(")") + 2 :].split()[19])
    except (OSError, ValueError, IndexError):
        return False
    return os.path.basename(exe) == "rollwatchd" and start == s.daemon_start_ticks


class Guard:
    """The client's checks (the same rules as src/guard.rs)."""

    def __init__(self, stale_ns: int, max_publishers: int):
        self.stale_ns = stale_ns
        self.foreign = max_publishers != 1
        self.publisher = None
        self.previous_publisher = None
        self.newest = None
        self.gap = None
        self.identity = None
        self.identity_ok = False

    def receive(self, publisher: int, s: StabilityStatus) -> None:
        if self.publisher is not None and publisher != self.publisher:
            if publisher == self.previous_publisher:
                self.foreign = True  # two publishers alive, interleaving
            self.previous_publisher, self.publisher = self.publisher, publisher
            self.gap = None
        elif self.publisher is None:
            self.publisher = publisher
            self.gap = None
        else:
            expected = self.newest.sequence + 1
            self.gap = None if s.sequence == expected else (expected, s.sequence)
        self.newest = s

    def judge(self, now_mono_ns: int):
        """None when the newest sample may be believed, else the reason why not."""
        s = self.newest
        if s is None:
            return "no data from rollwatchd yet"
        if s.version != STATUS_VERSION:
            return f"status layout version {s.version}, this client reads {STATUS_VERSION}"
        if self.foreign:
            return "foreign publisher on rollwatch/status"
        age = now_mono_ns - s.publish_mono_ns
        if age < -FUTURE_TOLERANCE_NS:
            return f"status stamped {-age // 1_000_000} ms ahead of this host's monotonic clock"
        if age > self.stale_ns:
            return f"no data from rollwatchd for {age // 1_000_000} ms"
        if self.gap is not None:
            return f"gap in the status sequence (expected {self.gap[0]}, got {self.gap[1]})"
        named = (s.daemon_pid, s.daemon_start_ticks)
        if self.identity != named:
            self.identity_ok = names_rollwatchd(s)
            self.identity = named
        if not self.identity_ok:
            return f"foreign publisher: pid {s.daemon_pid} is not rollwatchd"
        return None


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--prefix", default=None, help="iceoryx2 prefix ([daemon] iceoryx2_prefix)")
    ap.add_argument("--root-path", default=None, help="iceoryx2 root path ([daemon] iceoryx2_root_path; default: rollwatch's)")
    ap.add_argument("--count", type=int, default=10, help="statuses to print, then exit")
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds to wait in all")
    ap.add_argument("--stale-ms", type=int, default=1000, help="older than this is not believed")
    args = ap.parse_args()
    assert ctypes.sizeof(StabilityStatus) == 240

    config = rollwatch_config(args.prefix, args.root_path)
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
    service = (
        node.service_builder(iox2.ServiceName.new("rollwatch/status"))
        .publish_subscribe(StabilityStatus)
        .open()
    )
    guard = Guard(args.stale_ms * 1_000_000, service.static_config.max_publishers)
    subscriber = service.subscriber_builder().create()
    seen = 0
    started = time.monotonic()
    last_silence = None
    while seen < args.count and time.monotonic() - started < args.timeout:
        sample = subscriber.receive()
        now = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
        if sample is None:
            why = guard.judge(now)
            if why is not None and (last_silence is None or now - last_silence >= 1_000_000_000):
                if time.monotonic() - started >= args.stale_ms / 1000:
                    print(f"FAULT {why}")
                    last_silence = now
            node.wait(iox2.Duration.from_millis(10))
            continue
        s = sample.payload().contents
        guard.receive(sample.header.publisher_id.value, s)
        why = guard.judge(now)
        if why is None:
            print(f"{s.sequence} {level_name(s.level)} beta={s.beta_deg:.3f} margin={s.margin1_deg:.3f} hitch={s.hitch_pct:.0f}% fill={s.fill_pct:.0f}% tyre_roll={s.tyre_roll_deg:.2f} version={s.version}")
            seen += 1
            last_silence = None
        else:
            print(f"{s.sequence} FAULT {why}")
    return 0 if seen >= args.count else 1


if __name__ == "__main__":
    sys.exit(main())
