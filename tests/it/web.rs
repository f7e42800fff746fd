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
        let mut args = vec!["--config", cfg.to_str().unwrap()];
        args.extend_from_slice(extra);
        Web::start_with(dir, port, &args)
    }

    /// rollwatch-web at `port` with `args` alone; waits until it listens.
    fn start_with(dir: &Path, port: u16, args: &[&str]) -> Web {
        let log = dir.join(format!("web-{port}-{}.log", rig::now_s()));
        let child = Command::new(env!("CARGO_BIN_EXE_rollwatch-web"))
            .args(args)
            .args(["--listen", &format!("127.0.0.1:{port}")])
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

/// What in the page's `root` is outside the viewport or clips its text (empty:
/// nothing); `whole` also counts the page's height (the cab page fits the screen; the
/// office page scrolls down its list).
fn outside(b: &Browser, root: &str, whole: bool) -> Vec<String> {
    let v = b.js(
        &r#"
        const bad = [];
        const d = document.documentElement;
        if (d.scrollWidth > innerWidth) bad.push('page ' + d.scrollWidth + ' px wide in ' + innerWidth);
        if (WHOLE && d.scrollHeight > innerHeight) bad.push('page ' + d.scrollHeight + ' px high in ' + innerHeight);
        for (const e of document.querySelectorAll('ROOT *')) {
          if (e instanceof SVGElement && e.tagName !== 'svg') continue;
          const r = e.getBoundingClientRect();
          if (r.width === 0 && r.height === 0) continue;
          const name = e.id || e.className || e.tagName;
          const below = WHOLE && (r.bottom > innerHeight + 0.5 || r.top < -0.5);
          if (r.right > innerWidth + 0.5 || r.left < -0.5 || below)
            bad.push(name + ' outside the page: ' + JSON.stringify([r.left, r.top, r.right, r.bottom]));
          if (!(e instanceof SVGElement) && e.scrollWidth > e.clientWidth + 1 && e.clientWidth > 0)
            bad.push(name + ' clips its text (' + e.scrollWidth + ' > ' + e.clientWidth + ')');
        }
        return bad;
        "#
        .replace("ROOT", root)
        .replace("WHOLE", if whole { "true" } else { "false" }),
    );
    v.as_array()
        .map(|a| {
            a.iter()
                .map(|x| x.as_str().unwrap_or("").to_string())
                .collect()
        })
        .unwrap_or_default()
}

/// [`outside`] of the cab page with the band word `word`, the longest time to limit
/// and a long margin the page can show (set for the measurement only, in the same
/// turn of its event loop).
fn overflow(b: &Browser, word: &str) -> Vec<String> {
    b.js(&format!(
        "document.getElementById('word').textContent = '{word}'; \
         document.getElementById('ttl').textContent = 'not closing'; \
         document.getElementById('margin').textContent = '-12.3°'; return 0;"
    ));
    outside(b, "#cab", true)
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

/// Polls `script` in the page until it returns something truthy (not null, false, 0 or
/// ""); that value, or a panic naming `what` after `within`.
fn wait_js(b: &Browser, script: &str, what: &str, within: Duration) -> serde_json::Value {
    let end = Instant::now() + within;
    loop {
        let v = b.js(script);
        let truthy = match &v {
            serde_json::Value::Null => false,
            serde_json::Value::Bool(x) => *x,
            serde_json::Value::Number(n) => n.as_f64() != Some(0.0),
            serde_json::Value::String(s) => !s.is_empty(),
            _ => true,
        };
        if truthy {
            return v;
        }
        assert!(
            Instant::now() < end,
            "{what}: not within {within:?}; office page: {}",
            b.js(
                "return window.rollwatchOffice || window.rollwatchEvent || window.rollwatchStats;"
            )
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn the_office_page_shows_the_fleet_raises_an_overturn_until_acknowledged_and_opens_a_tractor_and_its_plot()
 {
    use crate::fleet::{Tractor, endpoint, router};
    if !have_chromium() {
        return;
    }
    let d = rig::test_dir("web-office");
    let zport = crate::fleet::free_port();
    let _router = router(zport);
    let mut calm = Tractor::new(&d, "north", zport, "replay/contour-15.log", 1.0, "");
    let _hill = Tractor::new(
        &d,
        "hill",
        zport,
        "replay/overturn-side-slope.log",
        3.0,
        "[alarm]\ncountdown_s = 2\n[recorder]\npost_s = 2\n",
    );
    let port = free_port();
    let mut web = Web::start_with(
        &d,
        port,
        &["--fleet", "farm", "--connect", &endpoint(zport)],
    );
    let b = Browser::new(&d, 1280, 800, false);
    b.open(&web.url());
    // Both tractors on their cards; north's level is its own, current.
    let north = wait_js(
        &b,
        "const c = (window.rollwatchOffice || {}).cards || {}; \
         return c.north && ['OK','CAUTION','WARNING','DANGER'].includes(c.north.band) && c.hill ? c.north.band : null;",
        "north's level and hill's card",
        Duration::from_secs(40),
    );
    eprintln!("north shows {north}");
    let card = b.js("return document.querySelector('.card[data-tractor=\"north\"]').textContent;");
    let card = card.as_str().unwrap_or("");
    assert!(card.contains("margin") && card.contains("slope"), "{card}");
    assert!(card.contains("last seen"), "{card}");

    // The overturn: across the page, with its place, until acknowledged.
    let alarm = wait_js(
        &b,
        "const a = (window.rollwatchOffice || {}).alarm; return a && a.kind === 'overturn' ? a : null;",
        "the overturn alarm",
        Duration::from_secs(60),
    );
    assert_eq!(alarm["tractor"], "hill", "{alarm}");
    let shown = b.js("const a = document.getElementById('alarm'); \
         return [a.hidden, a.textContent, a.getBoundingClientRect().width, innerWidth];");
    assert_eq!(shown[0], false, "{shown}");
    let text = shown[1].as_str().unwrap_or("");
    assert!(
        text.contains("OVERTURNED: hill") && text.contains("44.35") && text.contains("11.35"),
        "{text}"
    );
    assert!(
        shown[2].as_f64().unwrap() > 0.9 * shown[3].as_f64().unwrap() - 40.0,
        "{shown}"
    );
    keep_screenshot(&b, &d, "web-office-alarm-1280x800.png");
    // On a phone too, nothing wider than the screen.
    b.viewport(360, 740, true);
    std::thread::sleep(Duration::from_millis(300));
    let bad = outside(&b, "#office", false);
    assert!(bad.is_empty(), "360×740: {bad:#?}");
    keep_screenshot(&b, &d, "web-office-alarm-phone-360x740.png");
    b.viewport(1280, 800, false);
    // Still there 3 s later, unacknowledged.
    std::thread::sleep(Duration::from_secs(3));
    assert_eq!(
        b.js("return document.getElementById('alarm').hidden;"),
        false
    );
    let id = alarm["id"].as_u64().unwrap();
    b.js("document.getElementById('ack').click(); return 0;");
    let after = b.js("return window.rollwatchOffice.alarm;");
    assert!(
        after.is_null() || after["id"].as_u64() != Some(id),
        "{after}"
    );
    // Acknowledged here stays acknowledged after a reload.
    b.open(&web.url());
    wait_js(
        &b,
        "return (window.rollwatchOffice || {}).updates > 2;",
        "the office after a reload",
        Duration::from_secs(10),
    );
    let again = b.js("return window.rollwatchOffice.alarm;");
    assert!(
        again.is_null() || again["id"].as_u64() != Some(id),
        "{again}"
    );

    // The overturn's event among the incidents, with its plot.
    let plot = wait_js(
        &b,
        "const a = [...document.querySelectorAll('#incidents a.plot')] \
           .find((a) => a.closest('tr').textContent.includes('(overturn,')); return a ? a.getAttribute('href') : null;",
        "hill's overturn event with a plot link",
        Duration::from_secs(40),
    );
    let plot = plot.as_str().unwrap().to_string();
    assert!(plot.starts_with("/event/hill/"), "{plot}");
    b.open(&format!("http://127.0.0.1:{port}{plot}"));
    let ev = wait_js(
        &b,
        "const e = window.rollwatchEvent; return e && e.state !== 'loading' ? e : null;",
        "the event page",
        Duration::from_secs(20),
    );
    assert_eq!(ev["state"], "drawn", "{ev}");
    assert!(ev["rows"].as_u64().unwrap() > 20, "{ev}");
    assert!(ev["lines"].as_u64().unwrap() >= 3, "{ev}");
    let triggers = b.js("return [...document.querySelectorAll('#event-plot text')].map((t) => t.textContent).join('|');");
    assert!(
        triggers.as_str().unwrap().contains("overturn"),
        "{triggers}"
    );
    keep_screenshot(&b, &d, "web-office-event-1280x800.png");

    // A tractor's card opens its cab page: its level through the fleet, then FAULT
    // when it is switched off.
    b.open(&web.url());
    let href = wait_js(
        &b,
        "const a = document.querySelector('.card[data-tractor=\"north\"]'); return a ? a.getAttribute('href') : null;",
        "north's card",
        Duration::from_secs(10),
    );
    assert_eq!(href, "/tractor/north");
    b.js("document.querySelector('.card[data-tractor=\"north\"]').click(); return 0;");
    let (t, _) = b.wait_band_after("OK", 0, Duration::from_secs(15));
    eprintln!("north's cab page through the office: OK after {t:?}");
    wait_js(
        &b,
        "return document.querySelectorAll('#polar path.beta1').length === 1;",
        "north's envelope drawn",
        Duration::from_secs(10),
    );
    let title = b.js("return document.title;");
    assert_eq!(title, "rollwatch · north");
    // Its bridge held up (SIGSTOP: a link that delivers nothing but does not close):
    // its statuses stop — not current after the limit (3 s), and its liveliness token
    // goes with the link's lease (3 s, docs/fleet.md), whichever the office sees first.
    let mark = b.band_changes();
    let bridge = calm.bridge_pid();
    unsafe { libc::kill(bridge, libc::SIGSTOP) };
    let stalled = Instant::now();
    let (_, why) = b.wait_band_after("FAULT", mark, Duration::from_secs(8));
    let after = stalled.elapsed();
    eprintln!("north's bridge stopped: its cab page FAULT after {after:?}: {why:?}");
    unsafe { libc::kill(bridge, libc::SIGCONT) };
    assert!(
        why.contains("no status from north for") || why.contains("north is offline"),
        "{why}"
    );
    // The limit after the last status (2 a second), plus the page's turn.
    assert!(
        after >= Duration::from_millis(2400) && after < Duration::from_millis(4500),
        "{after:?}"
    );
    let mark = b.band_changes();
    let (back, _) = b.wait_band_after("OK", mark, Duration::from_secs(10));
    eprintln!("north's bridge resumed: OK after {back:?}");
    let mark = b.band_changes();
    let killed = Instant::now();
    calm.kill();
    let (_, why) = b.wait_band_after("FAULT", mark, Duration::from_secs(8));
    let after = killed.elapsed();
    eprintln!("north switched off: its cab page FAULT after {after:?}: {why:?}");
    assert!(why.contains("north"), "{why}");
    assert!(after < Duration::from_secs(5), "{after:?}");

    // The office server dies: the office page says so, and no card keeps a level.
    b.open(&web.url());
    wait_js(
        &b,
        "return (window.rollwatchOffice || {}).link === 'LIVE';",
        "the office live again",
        Duration::from_secs(10),
    );
    let t0 = Instant::now();
    web.kill();
    wait_js(
        &b,
        "return (window.rollwatchOffice || {}).link === 'FAULT';",
        "the office's FAULT",
        Duration::from_secs(3),
    );
    eprintln!("office server killed: FAULT after {:?}", t0.elapsed());
    let cards = b.js("return window.rollwatchOffice.cards;");
    for (name, c) in cards.as_object().unwrap() {
        assert_eq!(c["band"], "UNKNOWN", "{name}: {c}");
    }
}

#[test]
fn the_office_server_answers_only_what_it_serves_and_says_why_an_event_cannot_be_had() {
    use crate::fleet::{endpoint, router};
    let d = rig::test_dir("web-office-http");
    let zport = crate::fleet::free_port();
    let _router = router(zport);
    let port = free_port();
    let _web = Web::start_with(
        &d,
        port,
        &["--fleet", "farm", "--connect", &endpoint(zport)],
    );
    let get = |path: &str| http(port, "GET", path, &[], "");
    let (code, headers, body) = get("/");
    assert_eq!(code, 200);
    assert!(body.contains("office.js"), "{body}");
    assert!(
        headers.to_lowercase().contains("content-security-policy"),
        "{headers}"
    );
    for a in ["office.js", "office.css", "event.js", "cab.js"] {
        assert_eq!(get(&format!("/assets/{a}")).0, 200, "{a}");
    }
    assert_eq!(get("/tractor/north").0, 200);
    assert_eq!(get("/event/north/3").0, 200);
    // The cab server's own routes are not the office's.
    assert_eq!(get("/api/cab/stream").0, 404);
    // A tractor the office never heard of.
    let (code, _, body) = get("/api/fleet/tractor/nobody/stream");
    assert_eq!(code, 404, "{body}");
    assert!(body.contains("nobody"), "{body}");
    // An event: not a number; a name that is not a key; a tractor that does not answer.
    assert_eq!(get("/api/fleet/event/north/x").0, 400);
    let (code, _, body) = get("/api/fleet/event/no*rth/1");
    assert_eq!(code, 400, "{body}");
    // Once the office has reached the router (its first snapshot) …
    let end = Instant::now() + Duration::from_secs(20);
    while get("/api/fleet/office").0 != 200 {
        assert!(Instant::now() < end, "the office never reached the router");
        std::thread::sleep(Duration::from_millis(50));
    }
    let t0 = Instant::now();
    let (code, _, body) = get("/api/fleet/event/north/1");
    assert_eq!(code, 504, "{body}");
    assert!(body.contains("no answer from north"), "{body}");
    assert!(t0.elapsed() < Duration::from_secs(8), "{:?}", t0.elapsed());
    // A bridge that takes queries and never answers (a tractor's link that holds them):
    // two fetches wait their 5 s out, a third is refused at once, and when the two
    // are over the place is free again.
    let slow = crate::fleet::query_session(zport);
    let _never = {
        use zenoh::Wait;
        slow.declare_queryable("rollwatch/farm/slow/events/**")
            .wait()
            .unwrap()
    };
    std::thread::sleep(Duration::from_millis(500));
    let waiting: Vec<_> = (0..2)
        .map(|_| {
            std::thread::spawn(move || {
                let t0 = Instant::now();
                let r = http(port, "GET", "/api/fleet/event/slow/4", &[], "");
                (r.0, r.2, t0.elapsed())
            })
        })
        .collect();
    std::thread::sleep(Duration::from_millis(1000));
    let t0 = Instant::now();
    let (code, _, body) = get("/api/fleet/event/slow/4");
    assert_eq!(code, 503, "{body}");
    assert!(body.contains("being fetched already"), "{body}");
    assert!(
        t0.elapsed() < Duration::from_millis(500),
        "{:?}",
        t0.elapsed()
    );
    for w in waiting {
        let (code, body, took) = w.join().unwrap();
        assert_eq!(code, 504, "{body}");
        assert!(body.contains("no answer from slow"), "{body}");
        assert!(took >= Duration::from_secs(4), "{took:?}");
    }
    assert_eq!(
        get("/api/fleet/event/north/1").0,
        504,
        "the places are given back"
    );
    drop(slow);
    // Read-only: nothing but GET.
    assert_eq!(http(port, "POST", "/api/fleet/office", &[], "").0, 405);
    let (code, _, body) = get("/api/fleet/office");
    assert_eq!(code, 200, "{body}");
    let v: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(v["fleet"], "farm");
    assert_eq!(v["tractors"], serde_json::json!([]));
}
