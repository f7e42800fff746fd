//! include/rollwatch_status.h matches crates/rollwatch-core/src/status.rs: a C program compiled with gcc prints
//! offsetof/sizeof of every field, compared with Rust's.

use std::process::Command;

#[test]
fn c_header_layout_matches_rust() {
    let fields = rollwatch_core::status::layout();
    let mut c = String::from(
        "#include <stdio.h>\n#include <stddef.h>\n#include \"rollwatch_status.h\"\nint main(void) {\n",
    );
    c.push_str("  printf(\"size %zu %zu\\n\", sizeof(rollwatch_stability_status), _Alignof(rollwatch_stability_status));\n");
    for (name, _, _) in &fields {
        c.push_str(&format!(
            "  printf(\"{name} %zu %zu\\n\", offsetof(rollwatch_stability_status, {name}), sizeof(((rollwatch_stability_status*)0)->{name}));\n"
        ));
    }
    c.push_str("  return 0;\n}\n");
    let dir = std::env::temp_dir().join(format!("rollwatch-chdr-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("t.c"), c).unwrap();
    let include = concat!(env!("CARGO_MANIFEST_DIR"), "/include");
    let ok = Command::new("gcc")
        .args(["-std=c11", "-Wall", "-Werror", "-I", include, "-o"])
        .arg(dir.join("t"))
        .arg(dir.join("t.c"))
        .status()
        .expect("gcc runs");
    assert!(ok.success(), "the header does not compile");
    let out = String::from_utf8(Command::new(dir.join("t")).output().unwrap().stdout).unwrap();
    let mut lines = out.lines();
    assert_eq!(
        lines.next().unwrap(),
        format!(
            "size {} {}",
            std::mem::size_of::<rollwatch_core::status::StabilityStatus>(),
            std::mem::align_of::<rollwatch_core::status::StabilityStatus>()
        )
    );
    for ((name, off, size), line) in fields.iter().zip(lines) {
        assert_eq!(line, format!("{name} {off} {size}"), "field {name}");
    }
    assert_eq!(
        std::mem::size_of::<rollwatch_core::status::StabilityStatus>(),
        240
    );
}

/// What iceoryx2 carries is the core's struct under its versioned type name: the same
/// size and alignment (openers are matched on all three), the name the C header and the
/// Python mirror give.
#[test]
fn the_iceoryx2_sample_is_the_status_under_its_versioned_name() {
    use iceoryx2::prelude::ZeroCopySend;
    use rollwatch_core::status::{STATUS_TYPE_NAME, STATUS_VERSION, StabilityStatus};
    use rollwatch_ipc::services::StatusSample;
    assert_eq!(
        unsafe { <StatusSample as ZeroCopySend>::type_name() },
        STATUS_TYPE_NAME
    );
    assert!(STATUS_TYPE_NAME.ends_with(&format!(".v{STATUS_VERSION}")));
    assert_eq!(
        std::mem::size_of::<StatusSample>(),
        std::mem::size_of::<StabilityStatus>()
    );
    assert_eq!(
        std::mem::align_of::<StatusSample>(),
        std::mem::align_of::<StabilityStatus>()
    );
    let header = std::fs::read_to_string("include/rollwatch_status.h").unwrap();
    assert!(
        header.contains(STATUS_TYPE_NAME),
        "the C header names the type"
    );
    let py = std::fs::read_to_string("include/python/rollwatch_status.py").unwrap();
    assert!(
        py.contains(STATUS_TYPE_NAME),
        "the Python mirror names the type"
    );
    assert!(py.contains(&format!("\nSTATUS_VERSION = {STATUS_VERSION}\n")));
    assert!(header.contains(&format!(
        "#define ROLLWATCH_STATUS_VERSION {STATUS_VERSION}u"
    )));
    // The client rules name the version a client must check, and the type name.
    let rules = std::fs::read_to_string("docs/daemon.md").unwrap();
    assert!(
        rules.contains(&format!("`STATUS_VERSION` ({STATUS_VERSION})")),
        "docs/daemon.md's trust model names another STATUS_VERSION"
    );
    assert!(
        rules.contains(STATUS_TYPE_NAME),
        "docs/daemon.md names another type"
    );
    for older in 1..STATUS_VERSION {
        assert!(
            !rules.contains(&format!("`STATUS_VERSION` ({older})")),
            "docs/daemon.md still says version {older}"
        );
    }
}

/// Every flag and every level the core publishes is in the C header and the Python mirror
/// with the core's value (a flag added in Rust and forgotten there fails here).
#[test]
fn the_header_and_the_mirror_name_every_flag_and_level_with_its_value() {
    use rollwatch_core::monitor::Level;
    use rollwatch_core::status::FLAGS;
    let mut c =
        String::from("#include <stdio.h>\n#include \"rollwatch_status.h\"\nint main(void) {\n");
    for (_, name, _) in FLAGS {
        c.push_str(&format!("  printf(\"{name} %u\\n\", ROLLWATCH_{name});\n"));
    }
    for l in Level::ALL {
        let name = l.name();
        c.push_str(&format!(
            "  printf(\"{name} %d\\n\", (int)ROLLWATCH_{name});\n"
        ));
    }
    c.push_str("  return 0;\n}\n");
    let dir = std::env::temp_dir().join(format!("rollwatch-chdr-flags-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("f.c"), c).unwrap();
    let include = concat!(env!("CARGO_MANIFEST_DIR"), "/include");
    let ok = Command::new("gcc")
        .args(["-std=c11", "-Wall", "-Werror", "-I", include, "-o"])
        .arg(dir.join("f"))
        .arg(dir.join("f.c"))
        .status()
        .expect("gcc runs");
    assert!(ok.success(), "the header lacks a flag or a level");
    let out = String::from_utf8(Command::new(dir.join("f")).output().unwrap().stdout).unwrap();
    let want: Vec<String> = FLAGS
        .iter()
        .map(|(v, n, _)| format!("{n} {v}"))
        .chain(
            Level::ALL
                .iter()
                .map(|l| format!("{} {}", l.name(), *l as u8)),
        )
        .collect();
    assert_eq!(out.lines().collect::<Vec<_>>(), want);
    let py = std::fs::read_to_string("include/python/rollwatch_status.py").unwrap();
    for (v, name, _) in FLAGS {
        let bit = v.trailing_zeros();
        assert!(
            py.contains(&format!("\n{name} = 1 << {bit}\n")),
            "the Python mirror lacks {name} = 1 << {bit}"
        );
    }
    let names: Vec<String> = Level::ALL
        .iter()
        .map(|l| format!("\"{}\"", l.name()))
        .collect();
    assert!(
        py.contains(&format!("LEVELS = [{}]", names.join(", "))),
        "the Python mirror's LEVELS"
    );
}

/// README's flag table lists every flag with its bit, name and words, in the core's order.
#[test]
fn the_readme_lists_every_flag() {
    let readme = std::fs::read_to_string("README.md").unwrap();
    let rows: Vec<&str> = readme
        .lines()
        .skip_while(|l| !l.starts_with("### Status levels and flags"))
        .skip(1)
        .take_while(|l| !l.starts_with('#'))
        .filter(|l| l.starts_with("| ") && l.contains('`'))
        .collect();
    let want: Vec<String> = rollwatch_core::status::FLAGS
        .iter()
        .map(|(v, name, words)| format!("| {} | `{name}` | {words} |", v.trailing_zeros()))
        .collect();
    assert_eq!(rows.len(), want.len(), "{rows:#?}");
    for (row, w) in rows.iter().zip(&want) {
        assert!(
            row.starts_with(w.as_str()),
            "README: {row:?}, the core: {w:?}"
        );
    }
}
