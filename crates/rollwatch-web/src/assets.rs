//! The page's files, built into the binary: a tractor has no internet, and a page that
//! fetched anything from elsewhere would show nothing in a field (no CDN, no web font).

/// The cab page (the local daemon's, or `/tractor/NAME` at the office).
pub const CAB_HTML: &str = include_str!("../assets/cab.html");
/// The office page (`--fleet`).
pub const OFFICE_HTML: &str = include_str!("../assets/office.html");
/// An event of a tractor's black box, plotted (`--fleet`).
pub const EVENT_HTML: &str = include_str!("../assets/event.html");

/// The files under `/assets/`: name, content type, body.
const FILES: [(&str, &str, &str); 7] = [
    (
        "cab.js",
        "text/javascript; charset=utf-8",
        include_str!("../assets/cab.js"),
    ),
    (
        "cab.css",
        "text/css; charset=utf-8",
        include_str!("../assets/cab.css"),
    ),
    (
        "sound.js",
        "text/javascript; charset=utf-8",
        include_str!("../assets/sound.js"),
    ),
    (
        "office.js",
        "text/javascript; charset=utf-8",
        include_str!("../assets/office.js"),
    ),
    (
        "office.css",
        "text/css; charset=utf-8",
        include_str!("../assets/office.css"),
    ),
    (
        "event.js",
        "text/javascript; charset=utf-8",
        include_str!("../assets/event.js"),
    ),
    (
        "icon.svg",
        "image/svg+xml",
        include_str!("../assets/icon.svg"),
    ),
];

/// The content type and body of `/assets/<name>`.
pub fn find(name: &str) -> Option<(&'static str, &'static str)> {
    FILES
        .iter()
        .find(|(n, _, _)| *n == name)
        .map(|(_, t, b)| (*t, *b))
}

/// Every asset's name (the tests fetch each one).
pub fn names() -> impl Iterator<Item = &'static str> {
    FILES.iter().map(|(n, _, _)| *n)
}
