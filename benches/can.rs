//! CAN input speed (issue #4 targets: decoding a frame ≤ 30 ns median; candump parsing
//! ≥ 3 million lines/s). `cargo bench --bench can`.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rollwatch_core::can::input::SensorInput;
use rollwatch_core::can::j1939::J1939Id;
use rollwatch_core::can::message::decode;
use rollwatch_io::can::candump::{LogReader, parse_frame, parse_line};

fn decoding(c: &mut Criterion) {
    let ssi2 = parse_frame(b"0CF029E2#00007D00007D0005", 0).unwrap();
    let heading = parse_frame(b"09F112CC#FF725AFF7FFF7FFD", 0).unwrap();
    c.bench_function("decode_ssi2", |b| {
        b.iter(|| {
            decode(
                &J1939Id::from_raw(black_box(ssi2.id)),
                black_box(ssi2.payload()),
            )
        })
    });
    c.bench_function("decode_n2k_127250", |b| {
        b.iter(|| {
            decode(
                &J1939Id::from_raw(black_box(heading.id)),
                black_box(heading.payload()),
            )
        })
    });
    let cfg = rollwatch_io::config::load(Path::new("config/rollwatch.toml")).unwrap();
    let mut input = SensorInput::new(&cfg.sensors);
    c.bench_function("input_stage_ssi2_to_measurement", |b| {
        b.iter(|| input.handle_frame(black_box(&ssi2)))
    });
}

fn candump(c: &mut Criterion) {
    let line = "(1547753511.478075) can0 18EEFF47#4D74300400340220";
    let mut g = c.benchmark_group("candump");
    g.throughput(Throughput::Elements(1));
    g.bench_function("parse_line", |b| b.iter(|| parse_line(black_box(line))));
    // A whole log through the buffered reader: 10 000 lines of a real-looking bus.
    let mut text = String::new();
    for i in 0..10_000u32 {
        text.push_str(&format!(
            "(1547753511.{:06}) can0 {:08X}#{:016X}\n",
            i % 1_000_000,
            0x0CF0_0400 + (i % 97),
            u64::from(i).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ));
    }
    g.throughput(Throughput::Elements(10_000));
    g.bench_function("read_10k_lines", |b| {
        b.iter(|| {
            let mut r = LogReader::new(black_box(text.as_bytes()));
            let mut n = 0u32;
            while let Some(rec) = r.next_record() {
                n += rec.unwrap().is_ok() as u32;
            }
            n
        })
    });
    g.finish();
}

criterion_group!(benches, decoding, candump);
criterion_main!(benches);
