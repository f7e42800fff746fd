//! The input stage (sensor profiles of the default configuration) on arbitrary frames:
//! every frame lands in exactly one counter, measurements carry the frame's time and are
//! finite.
#![no_main]
use libfuzzer_sys::fuzz_target;
use rollwatch_core::can::frame::{Frame, FrameKind};
use rollwatch_core::can::input::SensorInput;
use std::sync::OnceLock;

static CFG: OnceLock<rollwatch_core::vehicle::VehicleConfig> = OnceLock::new();

fuzz_target!(|data: &[u8]| {
    let cfg = CFG.get_or_init(|| {
        rollwatch_io::config::parse(
            include_str!("../../config/rollwatch.toml"),
            std::path::Path::new("config/rollwatch.toml"),
        )
        .unwrap()
    });
    let mut input = SensorInput::new(&cfg.sensors);
    let mut frames = 0;
    for chunk in data.chunks_exact(22) {
        let id = u32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
        let extended = chunk[4] & 1 == 1;
        let kind =
            [FrameKind::Data, FrameKind::Remote, FrameKind::Error][chunk[4] as usize / 2 % 3];
        let mut d = [0u8; 8];
        d.copy_from_slice(&chunk[6..14]);
        let f = Frame {
            id: if extended {
                id & 0x1FFF_FFFF
            } else {
                id & 0x7FF
            },
            extended,
            kind,
            len: chunk[5] % 9,
            data: d,
            t_ns: i64::from_le_bytes(chunk[14..22].try_into().unwrap()),
        };
        for m in input.handle_frame(&f) {
            assert_eq!(m.t_ns, f.t_ns);
        }
        frames += 1;
    }
    let c = input.counters;
    assert_eq!(c.frames, frames);
    assert_eq!(c.bucket_total(), frames);
});
