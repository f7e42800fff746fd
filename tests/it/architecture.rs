//! ARCHITECTURE.md's invariants that a test can check, over the source text and
//! Cargo.lock: within each crate the modules import each other without cycles (a reader
//! can follow the code map from the bottom up); the core (`crates/rollwatch-core`)
//! depends on no adapter crate, directly or not, and touches no file, socket, process or
//! clock; each crate uses only the crates of the layers below it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The crates' source folders, relative to the workspace root.
const CRATE_SOURCES: [&str; 8] = [
    "crates/rollwatch-core/src",
    "crates/rollwatch-io/src",
    "crates/rollwatch-ipc/src",
    "crates/rollwatchd/src",
    "crates/rollwatch-display/src",
    "crates/rollwatch-cli/src",
    "crates/rollwatch-fleet/src",
    "crates/rollwatch-web/src",
];

/// A library's top-level modules (`SRC/X.rs` or `SRC/X/`), without the binaries.
fn modules(src: &str) -> BTreeMap<String, String> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join(src);
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(&src).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_stem().unwrap().to_string_lossy().to_string();
        if name == "lib" || name == "main" || name == "bin" {
            continue;
        }
        let text = if p.is_dir() {
            let mut t = String::new();
            for f in walk(&p) {
                t += &std::fs::read_to_string(f).unwrap();
            }
            t
        } else {
            std::fs::read_to_string(&p).unwrap()
        };
        out.insert(name, text);
    }
    out
}

fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut v = vec![];
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            v.extend(walk(&p));
        } else if p.extension().is_some_and(|x| x == "rs") {
            v.push(p);
        }
    }
    v
}

/// Which modules `text` refers to as `crate::NAME` (in `use` lines and paths alike),
/// outside of comments (a doc link is not a dependency) and its `#[cfg(test)]` tail.
fn imports(text: &str, names: &BTreeSet<String>) -> BTreeSet<String> {
    let code: String = text
        .split("#[cfg(test)]")
        .next()
        .unwrap_or(text)
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n");
    let code = code.as_str();
    let mut out = BTreeSet::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + 7..];
        let name: String = rest
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if names.contains(&name) {
            out.insert(name);
        }
        // `use crate::{a, b::c}`
        if rest.starts_with('{') {
            let group = &rest[1..rest.find('}').unwrap_or(rest.len())];
            for part in group.split(',') {
                let n: String = part
                    .trim()
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                if names.contains(&n) {
                    out.insert(n);
                }
            }
        }
    }
    out
}

/// The cycles of the import graph, each as its modules in order.
fn cycles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    // Tarjan's strongly connected components; a component of more than one module is a
    // cycle (a module importing itself through `crate::` is not one).
    struct T<'a> {
        g: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on: BTreeSet<&'a str>,
        out: Vec<Vec<String>>,
    }
    fn visit<'a>(t: &mut T<'a>, v: &'a str) {
        let i = t.index.len();
        t.index.insert(v, i);
        t.low.insert(v, i);
        t.stack.push(v);
        t.on.insert(v);
        for w in &t.g[v] {
            let w = w.as_str();
            if w == v {
                continue;
            }
            if !t.index.contains_key(w) {
                visit(t, w);
                let lw = t.low[w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if t.on.contains(w) {
                let iw = t.index[w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if t.low[v] == t.index[v] {
            let mut c = vec![];
            while let Some(w) = t.stack.pop() {
                t.on.remove(w);
                c.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if c.len() > 1 {
                c.sort();
                t.out.push(c);
            }
        }
    }
    let mut t = T {
        g: graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: vec![],
        on: BTreeSet::new(),
        out: vec![],
    };
    for v in graph.keys() {
        if !t.index.contains_key(v.as_str()) {
            visit(&mut t, v);
        }
    }
    t.out
}

/// No module of a crate reaches itself through the others: `crate::X` references
/// (what `cargo modules dependencies` would draw) form a graph without cycles, in every
/// crate of the workspace.
#[test]
fn the_modules_import_each_other_without_cycles() {
    for src in CRATE_SOURCES {
        let mods = modules(src);
        assert!(mods.len() >= 3, "{src}: too few modules found");
        let names: BTreeSet<String> = mods.keys().cloned().collect();
        let graph: BTreeMap<String, BTreeSet<String>> = mods
            .iter()
            .map(|(n, text)| (n.clone(), imports(text, &names)))
            .collect();
        let found = cycles(&graph);
        let explain: Vec<String> = found
            .iter()
            .map(|c| {
                let edges: Vec<String> = c
                    .iter()
                    .flat_map(|a| {
                        graph[a]
                            .iter()
                            .filter(move |b| c.contains(b) && *b != a)
                            .map(move |b| format!("{a} → {b}"))
                    })
                    .collect();
                format!("{{{}}}: {}", c.join(", "), edges.join(", "))
            })
            .collect();
        assert!(
            found.is_empty(),
            "{src}: import cycles:\n{}",
            explain.join("\n")
        );
    }
}

/// The packages `root` depends on, directly or not, by Cargo.lock (normal, build and dev
/// dependencies alike: the lock file does not tell them apart, so this is the stricter
/// check).
fn lock_closure(lock: &str, root: &str) -> BTreeSet<String> {
    let lock: toml::Table = toml::from_str(lock).unwrap();
    let packages = lock["package"].as_array().unwrap();
    let deps: BTreeMap<&str, Vec<&str>> = packages
        .iter()
        .map(|p| {
            let name = p["name"].as_str().unwrap();
            let d = p
                .get("dependencies")
                .and_then(|d| d.as_array())
                .map(|d| {
                    d.iter()
                        // "name" or "name version" when the lock holds two versions.
                        .map(|x| x.as_str().unwrap().split(' ').next().unwrap())
                        .collect()
                })
                .unwrap_or_default();
            (name, d)
        })
        .collect();
    let mut seen = BTreeSet::new();
    let mut todo = vec![root];
    while let Some(p) = todo.pop() {
        for d in deps.get(p).into_iter().flatten() {
            if seen.insert(d.to_string()) {
                todo.push(d);
            }
        }
    }
    seen
}

/// The adapter crates: IPC, CAN sockets, terminal, command line, plots, logging set-up,
/// file formats of the edges, systemd.
const ADAPTER_CRATES: [&str; 13] = [
    "iceoryx2",
    "socketcan",
    "clap",
    "ratatui",
    "crossterm",
    "plotters",
    "tracing-subscriber",
    "tracing-journald",
    "toml",
    "toml_edit",
    "serde_json",
    "indicatif",
    "sd-notify",
];

/// The core is the core: none of the adapter crates is among its dependencies, however
/// deep (checked on Cargo.lock, so a crate that pulls one in transitively is caught too).
#[test]
fn the_core_depends_on_no_adapter_crate() {
    let lock =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.lock")).unwrap();
    let core = lock_closure(&lock, "rollwatch-core");
    assert!(core.contains("nalgebra"), "the closure is read: {core:?}");
    let bad: Vec<&str> = ADAPTER_CRATES
        .iter()
        .copied()
        .filter(|c| core.contains(*c))
        .collect();
    assert!(bad.is_empty(), "rollwatch-core depends on {bad:?}");
    // And the check sees an adapter where there is one.
    let daemon = lock_closure(&lock, "rollwatchd");
    assert!(daemon.contains("iceoryx2") && daemon.contains("rollwatch-core"));
}

/// The workspace's crates and the ones of them each may use: the layers of
/// ARCHITECTURE.md, bottom up. A crate reaching sideways or up (the io crate into the
/// daemon, the display into the tool) fails here.
const LAYERS: [(&str, &[&str]); 9] = [
    ("rollwatch-core", &[]),
    ("rollwatch-io", &["rollwatch-core"]),
    ("rollwatch-ipc", &["rollwatch-core"]),
    (
        "rollwatchd",
        &["rollwatch-core", "rollwatch-io", "rollwatch-ipc"],
    ),
    (
        "rollwatch-display",
        &["rollwatch-core", "rollwatch-io", "rollwatch-ipc"],
    ),
    (
        "rollwatch-fleet",
        &["rollwatch-core", "rollwatch-io", "rollwatch-ipc"],
    ),
    (
        "rollwatch-web",
        &[
            "rollwatch-core",
            "rollwatch-io",
            "rollwatch-ipc",
            "rollwatch-fleet",
        ],
    ),
    (
        "rollwatch-cli",
        &[
            "rollwatch-core",
            "rollwatch-io",
            "rollwatch-ipc",
            "rollwatchd",
            "rollwatch-display",
            "rollwatch-fleet",
        ],
    ),
    (
        "rollwatch",
        &[
            "rollwatch-core",
            "rollwatch-io",
            "rollwatch-ipc",
            "rollwatchd",
            "rollwatch-display",
            "rollwatch-cli",
            "rollwatch-fleet",
            "rollwatch-web",
        ],
    ),
];

/// What third-party crates each layer must not pull in, however deep: a client of the
/// services needs the core and iceoryx2, not the daemon's or the terminal's crates (toml
/// it has: iceoryx2 reads its own configuration files); the files-and-sockets crate has
/// no iceoryx2, terminal, command line or plots; the daemon no terminal or plots; and only
/// rollwatch-fleet (and the tool and the web server above it) the network stack of
/// Zenoh; only rollwatch-web a web stack (axum, hyper) — and neither a terminal (the
/// office's terminal screen is rollwatch-cli's).
const FORBIDDEN: [(&str, &[&str]); 6] = [
    (
        "rollwatch-ipc",
        &[
            "socketcan",
            "clap",
            "ratatui",
            "crossterm",
            "plotters",
            "tracing-subscriber",
            "zenoh",
            "axum",
            "hyper",
        ],
    ),
    (
        "rollwatch-io",
        &[
            "iceoryx2",
            "clap",
            "ratatui",
            "crossterm",
            "plotters",
            "tracing-subscriber",
            "toml_edit",
            "indicatif",
            "sd-notify",
            "zenoh",
            "axum",
            "hyper",
        ],
    ),
    (
        "rollwatchd",
        &[
            "ratatui",
            "crossterm",
            "plotters",
            "indicatif",
            "toml_edit",
            "zenoh",
            "tokio",
            "axum",
            "hyper",
        ],
    ),
    ("rollwatch-display", &["zenoh", "tokio", "axum", "hyper"]),
    (
        "rollwatch-fleet",
        &["ratatui", "crossterm", "plotters", "axum", "hyper"],
    ),
    ("rollwatch-web", &["ratatui", "crossterm", "plotters"]),
];

/// The binaries as built: rollwatchd and the display link no Zenoh (the root package
/// depends on rollwatch-fleet for the tool's `fleet`, so the lock alone does not show
/// what each binary links); the fleet binary, the tool and the web server (its office
/// page, `--fleet`) do.
#[test]
fn only_the_fleet_programs_link_zenoh() {
    let links = |exe: &str| {
        let bytes = std::fs::read(exe).unwrap();
        let needle = b"zenoh_transport";
        bytes.windows(needle.len()).any(|w| w == needle)
    };
    assert!(
        !links(env!("CARGO_BIN_EXE_rollwatchd")),
        "rollwatchd links zenoh"
    );
    assert!(
        !links(env!("CARGO_BIN_EXE_rollwatch-display")),
        "rollwatch-display links zenoh"
    );
    assert!(links(env!("CARGO_BIN_EXE_rollwatch-fleet")));
    assert!(links(env!("CARGO_BIN_EXE_rollwatch")));
    assert!(links(env!("CARGO_BIN_EXE_rollwatch-web")));
}

/// The same for the web stack: hyper (under axum) is in rollwatch-web and nowhere
/// else — not in the daemon, the display or the tool.
#[test]
fn only_the_web_server_links_a_web_stack() {
    let links = |exe: &str| {
        let bytes = std::fs::read(exe).unwrap();
        let needle = b"/hyper-1.";
        bytes.windows(needle.len()).any(|w| w == needle)
    };
    for (name, exe) in [
        ("rollwatchd", env!("CARGO_BIN_EXE_rollwatchd")),
        ("rollwatch-display", env!("CARGO_BIN_EXE_rollwatch-display")),
        ("rollwatch-fleet", env!("CARGO_BIN_EXE_rollwatch-fleet")),
        ("rollwatch", env!("CARGO_BIN_EXE_rollwatch")),
    ] {
        assert!(!links(exe), "{name} links hyper");
    }
    assert!(links(env!("CARGO_BIN_EXE_rollwatch-web")));
}

#[test]
fn each_crate_uses_only_the_crates_below_it() {
    let lock =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.lock")).unwrap();
    let ours: BTreeSet<&str> = LAYERS.iter().map(|(c, _)| *c).collect();
    for (krate, allowed) in LAYERS {
        let closure = lock_closure(&lock, krate);
        let reached: BTreeSet<&str> = ours
            .iter()
            .copied()
            .filter(|c| closure.contains(*c))
            .collect();
        let allowed: BTreeSet<&str> = allowed.iter().copied().collect();
        assert!(
            reached.is_subset(&allowed),
            "{krate} reaches {:?}, beyond its layer",
            reached.difference(&allowed).collect::<Vec<_>>()
        );
        if krate != "rollwatch-core" {
            assert!(closure.contains("rollwatch-core"), "{krate}: closure read");
        }
    }
    for (krate, banned) in FORBIDDEN {
        let closure = lock_closure(&lock, krate);
        let bad: Vec<&str> = banned
            .iter()
            .copied()
            .filter(|c| closure.contains(*c))
            .collect();
        assert!(bad.is_empty(), "{krate} depends on {bad:?}");
    }
    // Every crate of the workspace is in the table.
    let members = std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("crates"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect::<BTreeSet<_>>();
    for m in &members {
        assert!(ours.contains(m.as_str()), "crates/{m} is not in LAYERS");
    }
}

/// The core touches no file, socket, process, environment or clock: time comes in with
/// the frames and `handle_timeout(now)`. (Its one use of `std` beyond data structures is
/// the envelope generator's worker threads, `std::thread::scope`.)
#[test]
fn the_core_reads_no_file_socket_or_clock() {
    let forbidden = [
        "std::fs",
        "std::net",
        "std::process",
        "std::env",
        "std::io",
        "SystemTime",
        "Instant",
        "libc::",
    ];
    for (name, text) in modules("crates/rollwatch-core/src") {
        for line in text.lines().filter(|l| !l.trim_start().starts_with("//")) {
            for f in forbidden {
                assert!(!line.contains(f), "core module {name} uses {f}: {line}");
            }
        }
    }
}

/// The graph itself is what the test above reads: a module refers to another exactly
/// when its text says `crate::NAME`, in a `use` group or a path.
#[test]
fn imports_are_read_from_use_groups_and_paths() {
    let names: BTreeSet<String> = ["a", "b", "c", "d"].iter().map(|s| s.to_string()).collect();
    let text = "/// [`crate::d`]\nuse crate::{a::X, b};\nfn f() { crate::c::g(); }\n#[cfg(test)]\nuse crate::d;";
    let got = imports(text, &names);
    assert_eq!(got, ["a", "b", "c"].iter().map(|s| s.to_string()).collect());
    let mut g = BTreeMap::new();
    g.insert("a".to_string(), ["b".to_string()].into());
    g.insert("b".to_string(), ["a".to_string()].into());
    g.insert("c".to_string(), ["a".to_string()].into());
    assert_eq!(cycles(&g), vec![vec!["a".to_string(), "b".to_string()]]);
}
