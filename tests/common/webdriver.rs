//! A real browser for the web page's tests: Debian's chromium, headless, driven over
//! WebDriver by chromedriver (both installed by .ci/run). The client is the few W3C
//! WebDriver calls the tests make, over HTTP/1.1 on the loopback (a crate for it would
//! bring a second HTTP stack to the tests for six requests). Without chromium the
//! tests say SKIPPED, and fail under CI.
#![allow(dead_code)]

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";

/// Whether the browser is here (in CI it must be).
pub fn have_chromium() -> bool {
    let ok = Path::new(CHROMIUM).exists() && Path::new(CHROMEDRIVER).exists();
    if !ok {
        assert!(
            std::env::var("CI").is_err(),
            "chromium and chromium-driver are required in CI"
        );
        eprintln!("SKIPPED: chromium / chromedriver not installed");
    }
    ok
}

/// A free port on the loopback (bound and released: a race only with other tests'
/// same trick, and chromedriver says so if it loses).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// One HTTP/1.1 request on the loopback; the status and the body.
pub fn http(
    port: u16,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &str,
) -> (u16, String, String) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    let mut req = format!(
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    for (k, v) in headers {
        req.push_str(&format!("{k}: {v}\r\n"));
    }
    if !body.is_empty() {
        req.push_str("Content-Type: application/json\r\n");
    }
    req.push_str("\r\n");
    req.push_str(body);
    s.write_all(req.as_bytes()).unwrap();
    // Read the head, then as much body as it announces (a server may keep the
    // connection open despite `Connection: close`).
    let mut raw = Vec::new();
    let mut buf = [0u8; 16384];
    let mut want: Option<usize> = None;
    loop {
        if want.is_none()
            && let Some(i) = raw.windows(4).position(|w| w == b"\r\n\r\n")
        {
            let head = String::from_utf8_lossy(&raw[..i]).to_ascii_lowercase();
            want = head
                .lines()
                .find_map(|l| l.strip_prefix("content-length:"))
                .and_then(|v| v.trim().parse::<usize>().ok())
                .map(|n| i + 4 + n);
        }
        if want.is_some_and(|n| raw.len() >= n) {
            break;
        }
        match s.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => raw.extend_from_slice(&buf[..n]),
        }
    }
    let text = String::from_utf8_lossy(&raw).to_string();
    let (head, rest) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let status = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let chunked = head.lines().any(|l| {
        l.to_ascii_lowercase()
            .starts_with("transfer-encoding: chunked")
    });
    let body = if chunked {
        dechunk(rest)
    } else {
        rest.to_string()
    };
    (status, head.to_string(), body)
}

fn dechunk(mut s: &str) -> String {
    let mut out = String::new();
    while let Some((size, rest)) = s.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
        if n == 0 || rest.len() < n {
            break;
        }
        out.push_str(&rest[..n]);
        s = rest[n..].trim_start_matches("\r\n");
    }
    out
}

/// chromedriver and one headless chromium session; both stopped by their PID on drop.
pub struct Browser {
    driver: Child,
    port: u16,
    session: String,
    profile: PathBuf,
}

impl Browser {
    /// A browser whose page area is `w`×`h` CSS pixels (`mobile`: a phone's viewport
    /// and touch), its profile in `dir`.
    pub fn new(dir: &Path, w: u32, h: u32, mobile: bool) -> Browser {
        let port = free_port();
        let driver = Command::new(CHROMEDRIVER)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromedriver");
        let end = Instant::now() + Duration::from_secs(20);
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(Instant::now() < end, "chromedriver did not listen");
            std::thread::sleep(Duration::from_millis(50));
        }
        let profile = dir.join(format!("chromium-profile-{port}"));
        std::fs::create_dir_all(&profile).unwrap();
        let caps = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": CHROMIUM,
                "args": [
                    "--headless=new", "--no-sandbox", "--disable-gpu",
                    "--disable-dev-shm-usage", "--no-first-run",
                    "--disable-background-networking", "--disable-extensions",
                    "--autoplay-policy=user-gesture-required",
                    format!("--user-data-dir={}", profile.display()),
                    format!("--window-size={w},{h}"),
                ]
            }
        }}});
        let mut b = Browser {
            driver,
            port,
            session: String::new(),
            profile,
        };
        let v = b.call("POST", "/session", Some(caps));
        b.session = v["sessionId"]
            .as_str()
            .unwrap_or_else(|| panic!("no session: {v}"))
            .to_string();
        b.viewport(w, h, mobile);
        b
    }

    fn call(&self, method: &str, path: &str, body: Option<Value>) -> Value {
        let body = body.map(|b| b.to_string()).unwrap_or_default();
        let (status, _, text) = http(self.port, method, path, &[], &body);
        let v: Value = serde_json::from_str(&text)
            .unwrap_or_else(|e| panic!("webdriver {method} {path}: {status} {e}: {text}"));
        assert!(
            status == 200,
            "webdriver {method} {path}: {status} {}",
            v["value"]
        );
        v["value"].clone()
    }

    fn at(&self, what: &str) -> String {
        format!("/session/{}/{what}", self.session)
    }

    /// The page area as a phone's or a desktop's (Chrome's device emulation).
    pub fn viewport(&self, w: u32, h: u32, mobile: bool) {
        self.call(
            "POST",
            &self.at("goog/cdp/execute"),
            Some(
                json!({"cmd": "Emulation.setDeviceMetricsOverride", "params": {
                    "width": w, "height": h, "deviceScaleFactor": if mobile { 2 } else { 1 },
                    "mobile": mobile
                }}),
            ),
        );
    }

    pub fn open(&self, url: &str) {
        self.call("POST", &self.at("url"), Some(json!({ "url": url })));
    }

    /// Runs `script` (a function body; `return` gives the value) in the page.
    pub fn js(&self, script: &str) -> Value {
        self.call(
            "POST",
            &self.at("execute/sync"),
            Some(json!({ "script": script, "args": [] })),
        )
    }

    /// The page's own view of its stream (`window.rollwatchStats`).
    pub fn stats(&self) -> Value {
        self.js("return window.rollwatchStats || null;")
    }

    /// The page's band now.
    pub fn band(&self) -> String {
        self.stats()["band"].as_str().unwrap_or("").to_string()
    }

    /// How many changes of band the page has made so far (a mark for [`Browser::wait_band_after`]).
    pub fn band_changes(&self) -> usize {
        self.stats()["bands"].as_array().map_or(0, Vec::len)
    }

    /// Waits until the page's band is `band`; the time it took.
    pub fn wait_band(&self, band: &str, within: Duration) -> Duration {
        self.wait_band_after(band, 0, within).0
    }

    /// Waits until the page has shown `band` at a change after the first `mark` changes
    /// (the page logs each change, so a band shown for a moment between two polls is
    /// not missed); the time it took and the change's words.
    pub fn wait_band_after(&self, band: &str, mark: usize, within: Duration) -> (Duration, String) {
        let t0 = Instant::now();
        loop {
            let s = self.stats();
            if let Some(c) = s["bands"]
                .as_array()
                .and_then(|a| a.iter().skip(mark).find(|c| c[1] == band))
            {
                return (t0.elapsed(), c[2].as_str().unwrap_or("").to_string());
            }
            assert!(
                t0.elapsed() < within,
                "the page did not show {band} within {within:?}; its changes: {}",
                s["bands"]
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// A PNG of the page.
    pub fn screenshot(&self) -> Vec<u8> {
        let v = self.call("GET", &self.at("screenshot"), None);
        base64_decode(v.as_str().unwrap_or(""))
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        if !self.session.is_empty() {
            let _ = http(
                self.port,
                "DELETE",
                &format!("/session/{}", self.session),
                &[],
                "",
            );
        }
        let _ = self.driver.kill();
        let _ = self.driver.wait();
        let _ = std::fs::remove_dir_all(&self.profile);
    }
}

fn base64_decode(s: &str) -> Vec<u8> {
    use base64::Engine;
    base64::engine::general_purpose::STANDARD
        .decode(s)
        .expect("the screenshot is base64")
}
