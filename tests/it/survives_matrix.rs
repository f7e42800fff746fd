//! README's "What it survives" table is checked against the tests that actually run:
//! every test it names exists (as `fn name(` in that file), every `survives_*` test of
//! tests/it/robustness.rs and tests/it/integrity.rs is in the table, and every bench or fuzz
//! target it names exists.

const README: &str = include_str!("../../README.md");

/// The table's rows: everything between the section heading and the next heading.
fn rows() -> Vec<&'static str> {
    let start = README
        .find("## What it survives")
        .expect("README has a \"What it survives\" section");
    let rest = &README[start..];
    let end = rest[3..].find("\n## ").map_or(rest.len(), |i| i + 3);
    rest[..end]
        .lines()
        .filter(|l| l.starts_with('|') && !l.starts_with("|---") && !l.starts_with("| what"))
        .collect()
}

/// The backticked references of a row: `tests/x.rs::name`, `benches/x.rs ...`,
/// `fuzz/fuzz_targets/x.rs`.
fn references(row: &str) -> Vec<&str> {
    row.split('`')
        .skip(1)
        .step_by(2)
        .filter(|r| r.starts_with("tests/") || r.starts_with("benches/") || r.starts_with("fuzz/"))
        .collect()
}

fn read(path: &str) -> String {
    std::fs::read_to_string(format!("{}/{path}", env!("CARGO_MANIFEST_DIR")))
        .unwrap_or_else(|e| panic!("{path}: {e}"))
}

#[test]
fn every_row_names_a_test_or_figure_that_exists() {
    let rows = rows();
    assert!(rows.len() >= 15, "{} rows", rows.len());
    for row in rows {
        let refs = references(row);
        assert!(!refs.is_empty(), "row without a test: {row}");
        for r in refs {
            if let Some((file, name)) = r.split_once("::") {
                let text = read(file);
                assert!(
                    text.contains(&format!("fn {name}(")),
                    "{file} has no test {name} (README row: {row})"
                );
            } else {
                let path = r.split_whitespace().next().unwrap();
                let text = read(path);
                // A flag the row quotes must be one the harness takes.
                for flag in r.split_whitespace().filter(|w| w.starts_with("--")) {
                    assert!(text.contains(flag), "{path} takes no {flag}");
                }
            }
        }
    }
}

#[test]
fn every_survives_test_is_in_the_table() {
    let table: String = rows().join("\n");
    for file in ["tests/it/robustness.rs", "tests/it/integrity.rs"] {
        let mut found = 0;
        for line in read(file).lines() {
            if let Some(rest) = line.strip_prefix("fn survives_") {
                let name = format!("survives_{}", rest.split('(').next().unwrap());
                assert!(
                    table.contains(&format!("{file}::{name}")),
                    "{file}::{name} is not in README's table"
                );
                found += 1;
            }
        }
        assert!(found >= 5, "{file}: {found} survives_ tests");
    }
    for target in [
        "decoders",
        "input_stage",
        "candump",
        "config",
        "envelope_cbor",
        "pipeline",
    ] {
        assert!(
            table.contains(&format!("fuzz/fuzz_targets/{target}.rs")),
            "fuzz target {target} is not in README's table"
        );
        read(&format!("fuzz/fuzz_targets/{target}.rs"));
    }
}

/// Every image README shows is in the repository (a `.gitignore` rule once kept the
/// display's screenshots out, and the README showed broken images on every clone).
#[test]
fn every_image_the_readme_links_is_tracked_by_git() {
    let root = env!("CARGO_MANIFEST_DIR");
    let inside = std::process::Command::new("git")
        .args(["-C", root, "rev-parse", "--is-inside-work-tree"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !inside {
        assert!(std::env::var("CI").is_err(), "CI runs on a git clone");
        eprintln!("SKIPPED: not a git work tree");
        return;
    }
    let images: Vec<&str> = README
        .split("![")
        .skip(1)
        .filter_map(|rest| rest.split_once("](")?.1.split_once(')').map(|(p, _)| p))
        .filter(|p| !p.starts_with("http"))
        .collect();
    assert!(images.len() >= 4, "{images:?}");
    for img in images {
        let tracked = std::process::Command::new("git")
            .args(["-C", root, "ls-files", "--error-unmatch", img])
            .output()
            .unwrap();
        assert!(
            tracked.status.success(),
            "README shows {img}, which git does not track"
        );
        assert!(
            std::path::Path::new(root).join(img).exists(),
            "README shows {img}, which does not exist"
        );
    }
}
