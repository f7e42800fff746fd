//! The candump log parser on arbitrary bytes, line by line through the buffered reader
//! as the daemon reads a log: no panic; whatever parses as a frame prints and re-parses
//! to the same frame (to the microsecond candump prints).
#![no_main]
use libfuzzer_sys::fuzz_target;
use rollwatch_io::can::candump::{LogReader, Record, format_frame, parse_line};

fuzz_target!(|data: &[u8]| {
    let mut reader = LogReader::new(data);
    while let Some(r) = reader.next_record() {
        let Ok(Ok(Record::Frame(f))) = r else {
            continue;
        };
        let mut text = String::new();
        format_frame(&mut text, &f).unwrap();
        let again = parse_line(&text).expect("a printed frame parses");
        let mut want = f.clone();
        want.frame.t_ns -= want.frame.t_ns.rem_euclid(1000);
        assert_eq!(again, Record::Frame(want), "{text}");
    }
});
