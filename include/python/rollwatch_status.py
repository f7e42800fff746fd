"""rollwatch's StabilityStatus for Python subscribers (official iceoryx2 bindings).

    pip install iceoryx2==0.10.0
    python3 rollwatch_status.py [--prefix PREFIX] [--count N]

Prints one line per status published by rollwatchd on "rollwatch/status". The
structure mirrors src/status.rs and include/rollwatch_status.h field by field.
"""

import argparse
import ctypes
import sys

import iceoryx2 as iox2

LEVELS = ["OK", "CAUTION", "WARNING", "DANGER", "FAULT"]


class StabilityStatus(ctypes.Structure):
    """The C layout of rollwatch.StabilityStatus.v1 (168 bytes)."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("level", ctypes.c_uint8),
        ("model", ctypes.c_uint8),
        ("implement", ctypes.c_uint8),
        ("_pad0", ctypes.c_uint8),
        ("sequence", ctypes.c_uint64),
        ("frame_t_ns", ctypes.c_int64),
        ("publish_t_ns", ctypes.c_int64),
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
        ("_pad1", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "rollwatch.StabilityStatus.v1"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--prefix", default=None, help="iceoryx2 prefix ([daemon] iceoryx2_prefix)")
    ap.add_argument("--count", type=int, default=10, help="statuses to print, then exit")
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds to wait in all")
    args = ap.parse_args()
    assert ctypes.sizeof(StabilityStatus) == 168

    config = iox2.config.default()
    if args.prefix:
        config.global_cfg.prefix = iox2.FileName.new(args.prefix)
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
    service = (
        node.service_builder(iox2.ServiceName.new("rollwatch/status"))
        .publish_subscribe(StabilityStatus)
        .open()
    )
    subscriber = service.subscriber_builder().create()
    seen = 0
    waited = 0.0
    while seen < args.count and waited < args.timeout:
        sample = subscriber.receive()
        if sample is None:
            node.wait(iox2.Duration.from_millis(10))
            waited += 0.01
            continue
        s = sample.payload().contents
        print(f"{s.sequence} {LEVELS[min(s.level, 4)]} beta={s.beta_deg:.3f} margin={s.margin1_deg:.3f} version={s.version}")
        seen += 1
    return 0 if seen >= args.count else 1


if __name__ == "__main__":
    sys.exit(main())
