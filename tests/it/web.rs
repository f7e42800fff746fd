//! rollwatch-web: the cab page in a real browser (Debian's chromium, headless, over
//! WebDriver) against rollwatchd replaying a recorded drive, and the server's rules
//! over plain HTTP and HTTPS. The browser tests say SKIPPED without chromium, and fail
//! under CI (which installs it).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::iox::Daemon;
use crate::common::rig;
use crate::common::webdriver::{Browser, free_port, have_chromium, http};

const DRIVE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/replay/turn-uphill-22-sprayer.log"
);

/// The page's stale limit in these tests (the server's default).
const STALE_MS: u64 = 1000;

/// A running rollwatch-web, stopped by its PID on drop.
struct Web {
    child: Option<Child>,
    port: u16,
    log: PathBuf,
}

impl Web {
    /// rollwatch-web on `cfg` at `port` with `extra` arguments; waits until it listens.
    fn start(cfg: &Path, dir: &Path, port: u16, extra: &[&str]) -> Web {
        let log = dir.join(format!("web-{port}-{}.log", rig::now_s()));
        let child = Command::new(env!("CARGO_BIN_EXE_rollwatch-web"))
            .arg("--config")
            .arg(cfg)
            .args(["--listen", &format!("127.0.0.1:{port}")])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        let mut w = Web {
            child: Some(child),
            port,
            log,
        };
        let end = Instant::now() + Duration::from_secs(20);
        while !w.said("listening on") {
            if let Some(st) = w.child.as_mut().unwrap().try_wait().unwrap() {
                panic!("rollwatch-web exited {st}: {}", w.stderr());
            }
            assert!(
                Instant::now() < end,
                "rollwatch-web did not listen: {}",
                w.stderr()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        w
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    fn said(&self, what: &str) -> bool {
        self.stderr().contains(what)
    }

    fn pid(&self) -> i32 {
        self.child.as_ref().map_or(0, |c| c.id() as i32)
    }

    fn url(&self) -> String {
        format!("http://127.0.0.1:{}/", self.port)
    }

    fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Drop for Web {
    fn drop(&mut self) {
        if let Some(c) = &self.child {
            // SIGCONT first: a test that stopped it may have failed before resuming it.
            unsafe { libc::kill(c.id() as i32, libc::SIGCONT) };
        }
        self.kill();
    }
}

/// A test's directory, configuration and daemon on their own iceoryx2 prefix.
struct Rig {
    dir: PathBuf,
    cfg: PathBuf,
    prefix: String,
}

impl Rig {
    fn new(tag: &str) -> Rig {
        Rig::with_daemon_extra(tag, "")
    }

    /// … with `extra` after the configuration's `[daemon]` table (more tables).
    fn with_daemon_extra(tag: &str, extra: &str) -> Rig {
        let dir = rig::test_dir(&format!("web-{tag}"));
        let prefix = rig::prefix(&format!("web{tag}"));
        let cfg = rig::Config::new(&dir, &prefix)
            .active_implement("sprayer")
            .heartbeat_ms(100)
            .no_state_dir()
            .daemon_extra(extra)
            .write();
        Rig { dir, cfg, prefix }
    }

    fn daemon(&self, log: &Path, looping: bool) -> Daemon {
        let mut c = Command::new(env!("CARGO_BIN_EXE_rollwatchd"));
        c.arg("--config").arg(&self.cfg);
        c.args([
            "--source",
            &format!("log:{}", log.display()),
            "--log-level",
            "error",
        ]);
        if looping {
            c.arg("--loop");
        }
        Daemon::new(
            c.stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        )
    }

    fn steady(&self) -> PathBuf {
        rig::steady_log(&self.dir, "steady.log", 12.0, 90.0, 30.0)
    }

    fn web(&self, port: u16, extra: &[&str]) -> Web {
        Web::start(&self.cfg, &self.dir, port, extra)
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        crate::common::iox::remove_shm(&self.prefix);
    }
}

/// Writes a screenshot into docs/screenshots when ROLLWATCH_WRITE_SCREENSHOTS=1 (the
/// README's pictures), else into the test's directory.
fn keep_screenshot(b: &Browser, dir: &Path, name: &str) {
    let png = b.screenshot();
    assert!(png.starts_with(b"\x89PNG"), "a PNG");
    let to = if std::env::var("ROLLWATCH_WRITE_SCREENSHOTS").is_ok() {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("docs/screenshots")
            .join(name)
    } else {
        dir.join(name)
    };
    std::fs::write(&to, png).unwrap();
}

/// What in the page is outside the viewport or clips its text (empty: nothing), with
/// the band word `word`, the longest time to limit and a long margin the page can
/// show (set for the measurement only, in the same turn of its event loop).
fn overflow(b: &Browser, word: &str) -> Vec<String> {
    let v = b.js(
        &r#"
        document.getElementById('word').textContent = 'WORD';
        document.getElementById('ttl').textContent = 'not closing';
        document.getElementById('margin').textContent = '-12.3°';
        const bad = [];
        const d = document.documentElement;
        if (d.scrollWidth > innerWidth) bad.push('page ' + d.scrollWidth + ' px wide in ' + innerWidth);
        if (d.scrollHeight > innerHeight) bad.push('page ' + d.scrollHeight + ' px high in ' + innerHeight);
        for (const e of document.querySelectorAll('#cab *')) {
          if (e instanceof SVGElement && e.tagName !== 'svg') continue;
          const r = e.getBoundingClientRect();
          if (r.width === 0 && r.height === 0) continue;
          const name = e.id || e.className || e.tagName;
          if (r.right > innerWidth + 0.5 || r.left < -0.5 || r.bottom > innerHeight + 0.5 || r.top < -0.5)
            bad.push(name + ' outside the page: ' + JSON.stringify([r.left, r.top, r.right, r.bottom]));
          if (!(e instanceof SVGElement) && e.scrollWidth > e.clientWidth + 1 && e.clientWidth > 0)
            bad.push(name + ' clips its text (' + e.scrollWidth + ' > ' + e.clientWidth + ')');
        }
        return bad;
        "#
        .replace("WORD", word),
    );
    v.as_array()
        .map(|a| {
            a.iter()
                .map(|x| x.as_str().unwrap_or("").to_string())
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn the_page_follows_a_drive_from_ok_to_danger_and_turns_to_fault_when_the_daemon_dies() {
    if !have_chromium() {
        return;
    }
    let r = Rig::new("drive");
    let web = r.web(free_port(), &[]);
    let b = Browser::new(&r.dir, 1280, 800, false);
    b.open(&web.url());
    // Before any daemon: waiting, never OK.
    b.wait_band("WAITING", Duration::from_secs(10));
    let mark = b.band_changes();
    let mut d = r.daemon(Path::new(DRIVE), false);
    let (t_ok, _) = b.wait_band_after("OK", mark, Duration::from_secs(25));
    let mark = b.band_changes();
    let (t_danger, _) = b.wait_band_after("DANGER", mark, Duration::from_secs(25));
    keep_screenshot(&b, &r.dir, "web-cab-danger-1280x800.png");
    let s = b.stats();
    eprintln!("OK after {t_ok:?}, then DANGER after {t_danger:?}; page: {s}");
    let shown = s["shown"].as_u64().unwrap_or(0);
    assert!(shown > 20, "the page showed {shown} statuses");
    // The values drawn are the status's.
    let margin = b.js("return document.getElementById('margin').textContent;");
    assert!(margin.as_str().unwrap_or("").ends_with('°'), "{margin}");

    // The daemon dies: FAULT within the stale limit and the server's own, said in words.
    let mark = b.band_changes();
    let killed = Instant::now();
    let _ = d.child().kill();
    let (_, why) = b.wait_band_after("FAULT", mark, Duration::from_secs(5));
    let to_fault = killed.elapsed();
    eprintln!("FAULT {to_fault:?} after the kill: {why:?}");
    assert!(why.contains("no data"), "{why}");
    assert!(
        to_fault <= Duration::from_millis(2 * STALE_MS + 500),
        "FAULT came {to_fault:?} after the daemon died"
    );
    // Values are struck through, not shown as now.
    let deco =
        b.js("return getComputedStyle(document.getElementById('margin')).textDecorationLine;");
    assert_eq!(deco, "line-through");
    drop(d);

    // A new daemon: the server finds it, the page follows without a reload.
    let mark = b.band_changes();
    let _d2 = r.daemon(&r.steady(), true);
    let (back, _) = b.wait_band_after("OK", mark, Duration::from_secs(20));
    eprintln!("OK again {back:?} after the daemon's restart");
}

#[test]
fn the_page_turns_to_fault_when_the_server_dies_or_stalls_and_reconnects_by_itself() {
    if !have_chromium() {
        return;
    }
    let r = Rig::new("server");
    let _d = r.daemon(&r.steady(), true);
    let port = free_port();
    let mut web = r.web(port, &[]);
    let b = Browser::new(&r.dir, 360, 740, true);
    b.open(&web.url());
    b.wait_band("OK", Duration::from_secs(20));

    // The server stalls (SIGSTOP: a hung process, a link that holds everything): the
    // connection stays open and silent — the page's own clock calls it.
    let mark = b.band_changes();
    unsafe { libc::kill(web.pid(), libc::SIGSTOP) };
    let t0 = Instant::now();
    let (_, why) = b.wait_band_after("FAULT", mark, Duration::from_secs(5));
    let stalled = t0.elapsed();
    eprintln!("server stopped: FAULT after {stalled:?}: {why:?}");
    assert!(why.contains("no data from the tractor"), "{why}");
    assert!(
        stalled >= Duration::from_millis(STALE_MS - 100),
        "{stalled:?}: too soon"
    );
    assert!(
        stalled <= Duration::from_millis(STALE_MS + 700),
        "{stalled:?}"
    );
    let mark = b.band_changes();
    unsafe { libc::kill(web.pid(), libc::SIGCONT) };
    let (resumed, _) = b.wait_band_after("OK", mark, Duration::from_secs(10));
    eprintln!("server resumed: OK after {resumed:?}");

    // The server dies: the connection drops, FAULT at once.
    let mark = b.band_changes();
    let t0 = Instant::now();
    web.kill();
    let (_, why) = b.wait_band_after("FAULT", mark, Duration::from_secs(3));
    let dropped = t0.elapsed();
    eprintln!("server killed: FAULT after {dropped:?}: {why:?}");
    assert!(
        dropped <= Duration::from_millis(STALE_MS + 500),
        "{dropped:?}"
    );
    // Down for 5 s: FAULT throughout.
    let end = Instant::now() + Duration::from_secs(5);
    while Instant::now() < end {
        assert_eq!(b.band(), "FAULT");
        std::thread::sleep(Duration::from_millis(100));
    }
    // Back on the same port: the page reconnects by itself.
    let mark = b.band_changes();
    let _web2 = r.web(port, &[]);
    let t0 = Instant::now();
    b.wait_band_after("OK", mark, Duration::from_secs(15));
    eprintln!("server restarted: OK after {:?}", t0.elapsed());
    assert!(b.stats()["reconnects"].as_u64().unwrap_or(0) >= 1 || b.band() == "OK");
}

#[test]
fn the_page_fits_a_phone_and_a_tablet_without_overflow() {
    if !have_chromium() {
        return;
    }
    let r = Rig::new("sizes");
    let _d = r.daemon(Path::new(DRIVE), true);
    let web = r.web(free_port(), &[]);
    for (w, h, mobile, name) in [
        (360, 740, true, "web-cab-phone-360x740.png"),
        (740, 360, true, "web-cab-phone-landscape-740x360.png"),
        (800, 1280, true, "web-cab-tablet-800x1280.png"),
        (1280, 800, false, "web-cab-1280x800.png"),
    ] {
        let b = Browser::new(&r.dir, w, h, mobile);
        b.open(&web.url());
        let end = Instant::now() + Duration::from_secs(25);
        while !matches!(b.band().as_str(), "OK" | "CAUTION" | "WARNING" | "DANGER") {
            assert!(Instant::now() < end, "{w}×{h}: no level: {}", b.stats());
            std::thread::sleep(Duration::from_millis(50));
        }
        // The envelope drawn: both curves.
        let curves = b
            .js("return document.querySelectorAll('#polar path.beta1, #polar path.beta2').length;");
        assert_eq!(curves, 2, "{w}×{h}: the envelope's curves");
        keep_screenshot(&b, &r.dir, name);
        for word in [
            "OK", "CAUTION", "WARNING", "DANGER", "FAULT", "SETTLING", "WAITING",
        ] {
            let bad = overflow(&b, word);
            assert!(bad.is_empty(), "{w}×{h}, {word}: {bad:#?}");
        }
    }
}

#[test]
fn an_overturn_fills_the_page_with_its_countdown_then_says_help_was_called() {
    if !have_chromium() {
        return;
    }
    let r = Rig::with_daemon_extra(
        "overturn",
        "[alarm]\ncountdown_s = 5\ncommand = [\"/bin/true\"]\n",
    );
    // A tractor lying on its side, 70°.
    let lying = rig::steady_log(&r.dir, "lying.log", 70.0, 90.0, 30.0);
    let web = r.web(free_port(), &[]);
    let b = Browser::new(&r.dir, 360, 740, true);
    b.open(&web.url());
    b.wait_band("WAITING", Duration::from_secs(10));
    let _d = r.daemon(&lying, false);
    let overturn = |b: &Browser| {
        b.js("const o = document.getElementById('overturn'); \
              return o.hidden ? '' : document.getElementById('overturn-detail').textContent;")
            .as_str()
            .unwrap_or("")
            .to_string()
    };
    let wait = |what: &str, within: Duration| {
        let end = Instant::now() + within;
        loop {
            let t = overturn(&b);
            if t.contains(what) {
                return t;
            }
            assert!(
                Instant::now() < end,
                "no {what:?} in the overturn box: {t:?}; {}",
                b.stats()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    let counting = wait("calling for help in", Duration::from_secs(15));
    eprintln!("overturn box: {counting:?}");
    let n: u32 = counting
        .split("calling for help in ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap();
    assert!((1..=5).contains(&n), "{counting}");
    keep_screenshot(&b, &r.dir, "web-cab-overturn-phone-360x740.png");
    // The box is across the page: as wide as the band.
    let widths = b.js(
        "return [document.getElementById('overturn').getBoundingClientRect().width, \
                 document.getElementById('band').getBoundingClientRect().width];",
    );
    assert_eq!(widths[0], widths[1], "{widths}");
    wait("help has been called", Duration::from_secs(10));
}

// ---- the server's rules over HTTP (no browser) --------------------------------------

fn header<'a>(head: &'a str, name: &str) -> Option<&'a str> {
    head.lines().find_map(|l| {
        let (k, v) = l.split_once(':')?;
        k.trim().eq_ignore_ascii_case(name).then(|| v.trim())
    })
}

#[test]
fn every_response_carries_the_security_headers_and_nothing_can_be_changed() {
    let r = Rig::new("headers");
    let web = r.web(free_port(), &[]);
    for path in [
        "/",
        "/assets/cab.js",
        "/assets/cab.css",
        "/assets/icon.svg",
        "/api/config",
        "/nothing",
    ] {
        let (status, head, _) = http(web.port, "GET", path, &[], "");
        assert!(
            status == 200 || (path == "/nothing" && status == 404),
            "{path}: {status}"
        );
        let csp = header(&head, "content-security-policy").unwrap_or("");
        assert!(
            csp.contains("default-src 'none'") && csp.contains("script-src 'self'"),
            "{path}: {csp}"
        );
        assert!(
            !csp.contains("unsafe-inline") && !csp.contains("unsafe-eval"),
            "{csp}"
        );
        assert_eq!(header(&head, "cache-control"), Some("no-store"), "{path}");
        assert_eq!(header(&head, "x-content-type-options"), Some("nosniff"));
        assert_eq!(header(&head, "x-frame-options"), Some("DENY"));
        assert_eq!(header(&head, "referrer-policy"), Some("no-referrer"));
    }
    // The page has no inline script or style, and names nothing outside this server.
    let (_, _, page) = http(web.port, "GET", "/", &[], "");
    assert!(
        !page.contains("<script>") && !page.contains("style="),
        "inline code"
    );
    for asset in rollwatch_web::assets::names().chain(std::iter::once("")) {
        let body = if asset.is_empty() {
            page.clone()
        } else {
            http(web.port, "GET", &format!("/assets/{asset}"), &[], "").2
        };
        for needle in ["http://", "https://", "//cdn", "fonts.googleapis"] {
            let hits: Vec<&str> = body
                .match_indices(needle)
                .map(|(i, _)| &body[i..(i + 40).min(body.len())])
                .filter(|s| !s.starts_with("http://www.w3.org/2000/svg"))
                .collect();
            assert!(hits.is_empty(), "{asset}: fetches from elsewhere: {hits:?}");
        }
    }
    // Read-only: no method but GET/HEAD is served.
    for m in ["POST", "PUT", "DELETE", "PATCH"] {
        let (status, _, _) = http(web.port, m, "/api/cab/status", &[], "{}");
        assert_eq!(status, 405, "{m}");
    }
}

#[test]
fn anywhere_but_the_loopback_needs_tls_and_a_token() {
    let r = Rig::new("expose");
    let out = Command::new(env!("CARGO_BIN_EXE_rollwatch-web"))
        .arg("--config")
        .arg(&r.cfg)
        .args(["--listen", "0.0.0.0:0"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("0.0.0.0:0") && err.contains("--tls-cert and --tls-key and --token-file"),
        "{err}"
    );

    // A token file others can read is refused, naming it.
    let token = r.dir.join("token");
    std::fs::write(&token, "abcdefghijklmnopqrstuvwxyz0123\n").unwrap();
    let set_mode = |m: u32| {
        std::fs::set_permissions(&token, std::os::unix::fs::PermissionsExt::from_mode(m)).unwrap()
    };
    set_mode(0o644);
    let out = Command::new(env!("CARGO_BIN_EXE_rollwatch-web"))
        .arg("--config")
        .arg(&r.cfg)
        .args(["--listen", &format!("127.0.0.1:{}", free_port())])
        .arg("--token-file")
        .arg(&token)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(78), "{err}");
    assert!(err.contains("readable by every user"), "{err}");
    set_mode(0o600);

    // With the token: refused without it, the address's token becomes a cookie.
    let web = r.web(free_port(), &["--token-file", token.to_str().unwrap()]);
    let (status, _, _) = http(web.port, "GET", "/api/cab/status", &[], "");
    assert_eq!(status, 401);
    let (status, head, _) = http(
        web.port,
        "GET",
        "/?token=abcdefghijklmnopqrstuvwxyz0123",
        &[],
        "",
    );
    assert_eq!(status, 303);
    assert_eq!(header(&head, "location"), Some("/"));
    let cookie = header(&head, "set-cookie").unwrap();
    assert!(
        cookie.contains("HttpOnly") && cookie.contains("SameSite=Strict"),
        "{cookie}"
    );
    let kv = cookie.split(';').next().unwrap();
    let (status, _, _) = http(web.port, "GET", "/api/config", &[("Cookie", kv)], "");
    assert_eq!(status, 200);
    let (status, _, _) = http(
        web.port,
        "GET",
        "/api/config",
        &[("Authorization", "Bearer abcdefghijklmnopqrstuvwxyz0123")],
        "",
    );
    assert_eq!(status, 200);
    let (status, _, _) = http(
        web.port,
        "GET",
        "/?token=abcdefghijklmnopqrstuvwxyz0124",
        &[],
        "",
    );
    assert_eq!(status, 401);
}

#[test]
fn over_tls_with_a_token_the_stream_carries_the_daemons_status() {
    let have = |c: &str, a: &str| {
        Command::new(c)
            .arg(a)
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !have("openssl", "version") || !have("curl", "--version") {
        assert!(
            std::env::var("CI").is_err(),
            "openssl and curl are required in CI"
        );
        eprintln!("SKIPPED: openssl or curl missing");
        return;
    }
    let r = Rig::new("tls");
    let (cert, key) = (r.dir.join("cert.pem"), r.dir.join("key.pem"));
    let ok = Command::new("openssl")
        .args([
            "req",
            "-x509",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
            "-nodes",
            "-days",
            "2",
            "-subj",
            "/CN=rollwatch-test",
        ])
        .args(["-addext", "subjectAltName=IP:127.0.0.1"])
        .arg("-keyout")
        .arg(&key)
        .arg("-out")
        .arg(&cert)
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(ok.success());
    let token = r.dir.join("token");
    std::fs::write(&token, "abcdefghijklmnopqrstuvwxyz0123\n").unwrap();
    std::fs::set_permissions(&token, std::os::unix::fs::PermissionsExt::from_mode(0o600)).unwrap();
    let _d = r.daemon(&r.steady(), true);
    let web = r.web(
        free_port(),
        &[
            "--tls-cert",
            cert.to_str().unwrap(),
            "--tls-key",
            key.to_str().unwrap(),
            "--token-file",
            token.to_str().unwrap(),
        ],
    );
    assert!(web.said("listening on https://"), "{}", web.stderr());
    let curl = |path: &str, extra: &[&str]| {
        let o = Command::new("curl")
            .args(["-s", "-S", "-i", "--max-time", "3", "--cacert"])
            .arg(&cert)
            .args(extra)
            .arg(format!("https://127.0.0.1:{}{path}", web.port))
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    let denied = curl("/api/cab/status", &[]);
    assert!(denied.starts_with("HTTP/1.1 401"), "{denied}");
    // The stream, for up to 3 s: statuses from the daemon, believed.
    let end = Instant::now() + Duration::from_secs(15);
    loop {
        let s = curl(
            "/api/cab/stream",
            &["-H", "Authorization: Bearer abcdefghijklmnopqrstuvwxyz0123"],
        );
        let head_ok = s.starts_with("HTTP/1.1 200")
            && s.to_ascii_lowercase().contains("strict-transport-security");
        let believed = s.lines().any(|l| {
            l.starts_with("data: {")
                && l.contains("\"believed\":true")
                && l.contains("\"level\":\"OK\"")
        });
        if head_ok && believed {
            break;
        }
        assert!(
            Instant::now() < end,
            "no believed status over TLS: {}",
            &s[..s.len().min(2000)]
        );
    }
    // Plain HTTP to the TLS port: no page (the handshake fails, counted).
    let (status, _, _) = http(web.port, "GET", "/", &[], "");
    assert_eq!(status, 0);
}

/// A TCP relay on the loopback that holds every chunk for `delay_ms` (changeable while
/// it runs): a link that queues — Wi-Fi retrying, a congested uplink.
struct DelayLine {
    port: u16,
    delay_ms: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl DelayLine {
    fn to(target: u16) -> DelayLine {
        use std::io::{Read, Write};
        use std::sync::atomic::Ordering;
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let delay_ms = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let d = delay_ms.clone();
        std::thread::spawn(move || {
            for client in listener.incoming().flatten() {
                let Ok(server) = std::net::TcpStream::connect(("127.0.0.1", target)) else {
                    continue;
                };
                for (mut from, mut to) in [
                    (client.try_clone().unwrap(), server.try_clone().unwrap()),
                    (server, client),
                ] {
                    let d = d.clone();
                    let (tx, rx) = std::sync::mpsc::channel::<(Instant, Vec<u8>)>();
                    std::thread::spawn(move || {
                        let mut buf = [0u8; 65536];
                        while let Ok(n) = from.read(&mut buf) {
                            if n == 0 {
                                break;
                            }
                            let due =
                                Instant::now() + Duration::from_millis(d.load(Ordering::Relaxed));
                            if tx.send((due, buf[..n].to_vec())).is_err() {
                                break;
                            }
                        }
                    });
                    std::thread::spawn(move || {
                        for (due, bytes) in rx {
                            std::thread::sleep(due.saturating_duration_since(Instant::now()));
                            if to.write_all(&bytes).is_err() {
                                break;
                            }
                        }
                        let _ = to.shutdown(std::net::Shutdown::Both);
                    });
                }
            }
        });
        DelayLine { port, delay_ms }
    }

    fn set_delay_ms(&self, ms: u64) {
        self.delay_ms
            .store(ms, std::sync::atomic::Ordering::Relaxed);
    }
}

#[test]
fn messages_that_arrive_late_are_a_fault_though_they_keep_coming() {
    if !have_chromium() {
        return;
    }
    let r = Rig::new("late");
    let _d = r.daemon(&r.steady(), true);
    let web = r.web(free_port(), &[]);
    let line = DelayLine::to(web.port);
    let b = Browser::new(&r.dir, 360, 740, true);
    b.open(&format!("http://127.0.0.1:{}/", line.port));
    b.wait_band("OK", Duration::from_secs(20));
    // Every message now 1.5 s late, and still twenty a second: without the page's
    // lateness check this would read as a fresh OK.
    let mark = b.band_changes();
    line.set_delay_ms(1500);
    let (_, why) = b.wait_band_after("FAULT", mark, Duration::from_secs(5));
    eprintln!("link delayed 1.5 s: FAULT: {why:?}");
    let shown_at_fault = b.stats()["shown"].as_u64().unwrap_or(0);
    // Still FAULT 4 s later, while messages keep arriving (the silence of the first
    // 1.5 s is long over): the page says they come late, and draws none as fresh.
    std::thread::sleep(Duration::from_secs(4));
    let s = b.stats();
    let why = s["why"].as_str().unwrap_or("").to_string();
    assert_eq!(s["band"], "FAULT", "{s}");
    assert!(why.contains("arriving") && why.contains("late"), "{why}");
    assert_eq!(
        s["shown"].as_u64().unwrap_or(0),
        shown_at_fault,
        "drawn as fresh while late"
    );
    // The link clears: OK again, by itself.
    let mark = b.band_changes();
    line.set_delay_ms(0);
    let (t, _) = b.wait_band_after("OK", mark, Duration::from_secs(10));
    eprintln!("link cleared: OK after {t:?}");
}
