//! The second integrity review (issue #26): the shared /tmp, the bus itself, and what
//! clients show. Each finding is a test here (the ones on a CAN socket in tests/vcan.rs,
//! run in the VM), each a row of README's "What it survives".

use crate::common;

use std::process::Command;

use common::rig;

fn text(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Finding 6: `--stale-ms` was unbounded (9 000 000 000 000 never showed FAULT on a stopped
/// daemon, u64::MAX wrapped to FAULT always). Now 100–10 000 ms, anything else a usage
/// error naming the option, in `rollwatch watch` and `rollwatch-display` alike.
#[test]
fn survives_an_absurd_stale_limit_refused_with_the_range() {
    let d = rig::test_dir("stale-ms");
    let cfg = rig::config(&d, &rig::prefix("stalems"), "", "");
    for bad in ["9000000000000", "18446744073709551615", "0", "99", "10001", "1.5"] {
        for bin in [env!("CARGO_BIN_EXE_rollwatch"), env!("CARGO_BIN_EXE_rollwatch-display")] {
            let mut c = Command::new(bin);
            if bin.ends_with("/rollwatch") {
                c.args(["watch", "--wait", "0"]);
            }
            let o = c
                .arg("--once")
                .args(["--stale-ms", bad])
                .arg("--config")
                .arg(&cfg)
                .output()
                .unwrap();
            let t = text(&o);
            assert_eq!(o.status.code(), Some(2), "{bin} --stale-ms {bad}: {t}");
            assert!(t.contains("--stale-ms"), "{bin} --stale-ms {bad}: {t}");
            assert!(t.contains("100") && t.contains("10000"), "{bin}: {t}");
        }
    }
    // The bounds themselves are taken, and the guard's arithmetic holds at the top.
    let g = rollwatch_ipc::guard::Guard::with_stale_ms(10_000);
    assert!(g.judge(i64::MAX).is_err());
    let o = rig::rollwatch(&cfg, &["watch", "--once", "--wait", "0", "--stale-ms", "100"])
        .output()
        .unwrap();
    assert_ne!(o.status.code(), Some(2), "{}", text(&o));
}
