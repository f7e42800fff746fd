//! The HTTP side (axum on tokio): the pages and their assets, the cab's live stream
//! (server-sent events), the access rule of `access` and the headers a security review
//! expects. It only reads: every route is GET (HEAD), nothing on it can change the
//! daemon. The routes are put together in `routes`.

use std::collections::VecDeque;
use std::convert::Infallible;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Duration;

use axum::extract::{Path, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::sse::{Event, Sse};
use axum::response::{IntoResponse, Response};
use tokio::sync::watch;

use crate::access::{self, Decision, Presented};
use crate::assets;
use crate::snapshot::{CabSnapshot, OfficeSnapshot, TractorStreams};

/// Counters (logged when the server stops).
#[derive(Debug, Default)]
pub struct Counters {
    pub pages_opened: AtomicU64,
    pub streams_refused: AtomicU64,
    pub denied: AtomicU64,
}

/// The office's side (`--fleet`): its snapshot, every tractor's cab stream, and the
/// session that asks a tractor's bridge for an event.
#[derive(Clone)]
pub struct FleetApp {
    pub office: watch::Receiver<OfficeSnapshot>,
    pub streams: TractorStreams,
    /// Set once the router is reached.
    pub session: Arc<std::sync::OnceLock<zenoh::Session>>,
    /// Event fetches under way (at most `office_routes::EVENT_FETCHES` at once: each
    /// holds a thread and up to an event's bytes).
    pub fetching: Arc<AtomicUsize>,
    pub fleet: Arc<str>,
}

/// The server's shared state.
#[derive(Clone)]
pub struct AppState {
    /// The local daemon's cab stream (the cab server).
    pub cab: watch::Receiver<CabSnapshot>,
    /// The fleet (the office server): `/` is the office page.
    pub fleet: Option<FleetApp>,
    pub token: Option<Arc<str>>,
    pub tls: bool,
    /// The page calls the data stale after this long without a message, ms.
    pub stale_ms: u64,
    pub streams: Arc<AtomicUsize>,
    pub max_streams: usize,
    pub counters: Arc<Counters>,
    /// The tractor's name for the page's title.
    pub title: Arc<str>,
}

/// The Content-Security-Policy of every response: nothing but this origin's own files,
/// no inline script or style, no frames, no forms.
pub const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; \
     connect-src 'self'; manifest-src 'self'; base-uri 'none'; form-action 'none'; \
     frame-ancestors 'none'";

pub(crate) async fn security_headers(
    State(st): State<AppState>,
    req: Request,
    next: Next,
) -> Response {
    let mut resp = next.run(req).await;
    let h = resp.headers_mut();
    let set = |h: &mut HeaderMap, k: header::HeaderName, v: &'static str| {
        h.insert(k, HeaderValue::from_static(v));
    };
    set(h, header::CONTENT_SECURITY_POLICY, CSP);
    set(h, header::X_CONTENT_TYPE_OPTIONS, "nosniff");
    set(h, header::REFERRER_POLICY, "no-referrer");
    set(h, header::X_FRAME_OPTIONS, "DENY");
    // Live data and the page alike: never from a cache (an old page or an old status
    // shown as the present is what this program exists to prevent).
    set(h, header::CACHE_CONTROL, "no-store");
    set(h, header::PRAGMA, "no-cache");
    h.insert(
        header::HeaderName::from_static("cross-origin-opener-policy"),
        HeaderValue::from_static("same-origin"),
    );
    h.insert(
        header::HeaderName::from_static("cross-origin-resource-policy"),
        HeaderValue::from_static("same-origin"),
    );
    h.insert(
        header::HeaderName::from_static("permissions-policy"),
        HeaderValue::from_static(
            "geolocation=(), camera=(), microphone=(), usb=(), serial=(), bluetooth=(), payment=()",
        ),
    );
    if st.tls {
        set(h, header::STRICT_TRANSPORT_SECURITY, "max-age=31536000");
    }
    resp
}

pub(crate) async fn require_token(
    State(st): State<AppState>,
    req: Request,
    next: Next,
) -> Response {
    let hs = req.headers();
    let p = Presented {
        authorization: hs.get(header::AUTHORIZATION).and_then(|v| v.to_str().ok()),
        cookie: hs.get(header::COOKIE).and_then(|v| v.to_str().ok()),
        query: req.uri().query(),
    };
    match access::decide(st.token.as_deref(), p) {
        Decision::Allow => next.run(req).await,
        Decision::SetCookieAndRedirect => {
            let token = st.token.as_deref().unwrap_or("");
            let secure = if st.tls { "; Secure" } else { "" };
            let cookie = format!(
                "{}={token}; Path=/; HttpOnly; SameSite=Strict{secure}",
                access::COOKIE
            );
            let mut r = StatusCode::SEE_OTHER.into_response();
            if let (Ok(c), Ok(l)) = (
                HeaderValue::from_str(&cookie),
                HeaderValue::from_str(req.uri().path()),
            ) {
                r.headers_mut().insert(header::SET_COOKIE, c);
                r.headers_mut().insert(header::LOCATION, l);
            }
            r
        }
        Decision::Deny => {
            st.counters.denied.fetch_add(1, Ordering::Relaxed);
            (
                StatusCode::UNAUTHORIZED,
                [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
                "This rollwatch page needs its access token: open the address you were given \
                 with ?token=… once (docs/web.md).\n",
            )
                .into_response()
        }
    }
}

pub(crate) async fn not_found() -> Response {
    (
        StatusCode::NOT_FOUND,
        [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
        "not found\n",
    )
        .into_response()
}

fn html(body: &'static str) -> Response {
    ([(header::CONTENT_TYPE, "text/html; charset=utf-8")], body).into_response()
}

pub(crate) async fn cab_page() -> Response {
    html(assets::CAB_HTML)
}

pub(crate) async fn office_page() -> Response {
    html(assets::OFFICE_HTML)
}

pub(crate) async fn event_page() -> Response {
    html(assets::EVENT_HTML)
}

pub(crate) async fn asset(Path(name): Path<String>) -> Response {
    match assets::find(&name) {
        Some((ctype, body)) => ([(header::CONTENT_TYPE, ctype)], body).into_response(),
        None => not_found().await,
    }
}

/// What the page needs before its stream: the stale limit, the stream's layout, the
/// title.
pub(crate) async fn page_config(State(st): State<AppState>) -> Response {
    let v = serde_json::json!({
        "v": crate::cab_stream::STREAM_VERSION,
        "stale_ms": st.stale_ms,
        "title": st.title.as_ref(),
        "fleet": st.fleet.as_ref().map(|f| f.fleet.as_ref()),
    });
    ([(header::CONTENT_TYPE, "application/json")], v.to_string()).into_response()
}

pub(crate) async fn cab_status(State(st): State<AppState>) -> Response {
    let snap = st.cab.borrow().clone();
    match snap.status {
        Some(s) => ([(header::CONTENT_TYPE, "application/json")], s.to_string()).into_response(),
        None => (
            StatusCode::SERVICE_UNAVAILABLE,
            [(header::CONTENT_TYPE, "application/json")],
            r#"{"level":"FAULT","reason":"the server has not read the daemon yet"}"#,
        )
            .into_response(),
    }
}

/// Frees a place counted in its `AtomicUsize` when dropped: a stream's when the stream
/// ends (the page went away), an event fetch's when it ends.
pub(crate) struct StreamSlot(pub(crate) Arc<AtomicUsize>);

impl Drop for StreamSlot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}

struct StreamState {
    rx: watch::Receiver<CabSnapshot>,
    status_seq: u64,
    envelope_seq: u64,
    queue: VecDeque<Event>,
    started: bool,
    _slot: StreamSlot,
}

/// A reconnecting EventSource waits this long after a drop.
pub(crate) const RETRY: Duration = Duration::from_millis(1000);

/// A place for one more stream, or the answer that there is none (`--max-pages`).
pub(crate) fn stream_slot(st: &AppState) -> Result<StreamSlot, Response> {
    let open = st.streams.fetch_add(1, Ordering::Relaxed);
    let slot = StreamSlot(st.streams.clone());
    if open >= st.max_streams {
        st.counters.streams_refused.fetch_add(1, Ordering::Relaxed);
        return Err((
            StatusCode::SERVICE_UNAVAILABLE,
            [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
            format!("{} pages are open already (--max-pages)\n", st.max_streams),
        )
            .into_response());
    }
    st.counters.pages_opened.fetch_add(1, Ordering::Relaxed);
    Ok(slot)
}

pub(crate) async fn cab_stream(State(st): State<AppState>) -> Response {
    cab_sse(&st, st.cab.clone())
}

/// The cab stream of `rx` (the local daemon's, or a tractor's through the fleet).
pub(crate) fn cab_sse(st: &AppState, rx: watch::Receiver<CabSnapshot>) -> Response {
    let slot = match stream_slot(st) {
        Ok(s) => s,
        Err(r) => return r,
    };
    let state = StreamState {
        rx,
        status_seq: 0,
        envelope_seq: 0,
        queue: VecDeque::new(),
        started: false,
        _slot: slot,
    };
    let stream = futures_util::stream::unfold(state, |mut s| async move {
        loop {
            if let Some(e) = s.queue.pop_front() {
                return Some((Ok::<Event, Infallible>(e), s));
            }
            if !s.started {
                s.started = true;
                s.queue
                    .push_back(Event::default().retry(RETRY).comment("rollwatch"));
            } else if s.rx.changed().await.is_err() {
                // The reader is gone: the server is stopping. The page hears the close.
                return None;
            }
            let snap = s.rx.borrow_and_update().clone();
            if snap.envelope_seq != s.envelope_seq {
                s.envelope_seq = snap.envelope_seq;
                if let Some(e) = &snap.envelope {
                    s.queue
                        .push_back(Event::default().event("envelope").data(e.as_ref()));
                }
            }
            if snap.status_seq != s.status_seq {
                s.status_seq = snap.status_seq;
                if let Some(m) = &snap.status {
                    s.queue
                        .push_back(Event::default().event("status").data(m.as_ref()));
                }
            }
        }
    });
    let mut r = Sse::new(stream).into_response();
    r.headers_mut()
        .insert("x-accel-buffering", HeaderValue::from_static("no"));
    r
}
