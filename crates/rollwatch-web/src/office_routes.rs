//! The office server's own routes (`--fleet`): the office snapshot as a stream and
//! once, a tractor's cab stream, and an event's series fetched from the tractor's
//! bridge (`events/<id>`) for the event page's plot. Read-only, as every route.

use std::convert::Infallible;
use std::sync::atomic::Ordering;
use std::time::Duration;

use axum::extract::{Path, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::sse::{Event, Sse};
use axum::response::{IntoResponse, Response};
use rollwatch_fleet::keys::TractorKeys;
use zenoh::Wait;

use crate::server::{AppState, FleetApp, RETRY, StreamSlot, cab_sse, not_found, stream_slot};

/// The largest event file the office fetches for a plot (a black box's event is a few
/// MB at most: `[recorder]` bounds).
pub const EVENT_MAX_BYTES: usize = 64 << 20;
/// Event fetches at once; more are answered 503 (counted with the refused streams).
pub const EVENT_FETCHES: usize = 2;
/// How long a tractor's bridge has to answer for an event.
const EVENT_TIMEOUT: Duration = Duration::from_secs(5);

fn fleet(st: &AppState) -> Option<&FleetApp> {
    st.fleet.as_ref()
}

fn text(code: StatusCode, body: String) -> Response {
    (
        code,
        [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
        body,
    )
        .into_response()
}

fn json(body: String) -> Response {
    ([(header::CONTENT_TYPE, "application/json")], body).into_response()
}

/// `GET /api/fleet/office`: the office snapshot now.
pub async fn office_now(State(st): State<AppState>) -> Response {
    let Some(f) = fleet(&st) else {
        return not_found().await;
    };
    let snap = f.office.borrow().clone();
    match snap.json {
        Some(j) => json(j.to_string()),
        None => text(
            StatusCode::SERVICE_UNAVAILABLE,
            "the office has not read the fleet yet\n".into(),
        ),
    }
}

/// `GET /api/fleet/stream`: every office snapshot (`event: office`), the newest when a
/// page is slow.
pub async fn office_stream(State(st): State<AppState>) -> Response {
    let Some(f) = fleet(&st) else {
        return not_found().await;
    };
    let slot = match stream_slot(&st) {
        Ok(s) => s,
        Err(r) => return r,
    };
    let rx = f.office.clone();
    let first = Event::default().retry(RETRY).comment("rollwatch office");
    let stream = futures_util::stream::unfold(
        (rx, 0u64, Some(first), slot),
        |(mut rx, seen, first, slot)| async move {
            if let Some(e) = first {
                return Some((Ok::<Event, Infallible>(e), (rx, seen, None, slot)));
            }
            loop {
                let snap = rx.borrow_and_update().clone();
                if snap.seq != seen
                    && let Some(j) = snap.json
                {
                    let e = Event::default().event("office").data(j.as_ref());
                    return Some((Ok(e), (rx, snap.seq, None, slot)));
                }
                if rx.changed().await.is_err() {
                    return None;
                }
            }
        },
    );
    let mut r = Sse::new(stream).into_response();
    r.headers_mut()
        .insert("x-accel-buffering", HeaderValue::from_static("no"));
    r
}

/// `GET /api/fleet/tractor/{name}/stream`: the tractor's cab stream.
pub async fn tractor_stream(State(st): State<AppState>, Path(name): Path<String>) -> Response {
    let Some(f) = fleet(&st) else {
        return not_found().await;
    };
    let rx = f.streams.lock().ok().and_then(|m| m.get(&name).cloned());
    match rx {
        Some(rx) => cab_sse(&st, rx),
        None => text(
            StatusCode::NOT_FOUND,
            format!("the office has not heard of a tractor {name:?}\n"),
        ),
    }
}

/// A number as JSON, `null` when it is not finite (blind).
fn finite(v: f64) -> serde_json::Value {
    if v.is_finite() {
        v.into()
    } else {
        serde_json::Value::Null
    }
}

/// The event page's data: the series `rollwatch events plot` draws.
pub fn series_json(s: &rollwatch_io::event_file::EventSeries) -> serde_json::Value {
    let rows: Vec<_> = s
        .rows
        .iter()
        .map(|r| {
            serde_json::json!([
                finite(r.0),
                finite(r.1),
                finite(r.2),
                finite(r.3),
                finite(r.4),
                r.5
            ])
        })
        .collect();
    let triggers: Vec<_> = s
        .triggers
        .iter()
        .map(|(t, what)| serde_json::json!([finite(*t), what]))
        .collect();
    serde_json::json!({
        "v": crate::office_json::OFFICE_VERSION,
        "title": s.title,
        "columns": ["t_s", "beta_deg", "beta_eff_deg", "beta1_deg", "margin1_deg", "level"],
        "rows": rows,
        "triggers": triggers,
    })
}

/// Why an event could not be had.
#[derive(Debug)]
enum EventError {
    Name(String),
    NoAnswer(String),
    Refused(String),
    TooLarge(usize),
    Bad(String),
}

/// Asks the bridge of `tractor` for event `id` and reads it (blocking: on tokio's
/// blocking pool).
fn fetch_event(
    session: &zenoh::Session,
    fleet: &str,
    tractor: &str,
    id: u64,
) -> Result<serde_json::Value, EventError> {
    rollwatch_io::config::check_key_name(tractor).map_err(|e| EventError::Name(e.to_string()))?;
    let key = TractorKeys::new(fleet, tractor).event(id);
    // Our own deadline: Zenoh's own timeout answers with an error reply that reads
    // like a refusal, so it is set past ours and never reached.
    let deadline = std::time::Instant::now() + EVENT_TIMEOUT;
    let replies = session
        .get(&key)
        .timeout(EVENT_TIMEOUT + Duration::from_secs(2))
        .wait()
        .map_err(|e| EventError::NoAnswer(e.to_string()))?;
    let mut refused = None;
    let mut timed_out = false;
    loop {
        let reply = match replies.recv_deadline(deadline) {
            Ok(Some(r)) => r,
            Ok(None) => {
                timed_out = true;
                break;
            }
            // Every reply in: the query is over.
            Err(_) => break,
        };
        match reply.result() {
            Ok(sample) => {
                let bytes = sample.payload().to_bytes();
                if bytes.len() > EVENT_MAX_BYTES {
                    return Err(EventError::TooLarge(bytes.len()));
                }
                let name = format!("event {id} of {tractor}");
                let ev = rollwatch_io::event_file::parse(&bytes, &name).map_err(EventError::Bad)?;
                let mut v = series_json(&rollwatch_io::event_file::EventSeries::of(id, &ev));
                v["tractor"] = tractor.into();
                v["id"] = id.into();
                v["bytes"] = bytes.len().into();
                v["cut_bytes"] = ev.trailing_bytes.into();
                return Ok(v);
            }
            Err(e) => {
                refused = Some(
                    e.payload()
                        .try_to_string()
                        .map_or_else(|_| "refused".to_string(), |s| s.into_owned()),
                )
            }
        }
    }
    Err(match refused {
        Some(r) => EventError::Refused(r),
        None if timed_out => EventError::NoAnswer(format!(
            "no answer from {tractor} within {} s (its link holds the question, or its \
             bridge is stalled)",
            EVENT_TIMEOUT.as_secs()
        )),
        None => EventError::NoAnswer(format!(
            "no answer from {tractor} (offline, or its bridge is down)"
        )),
    })
}

/// `GET /api/fleet/event/{tractor}/{id}`: the event's series as JSON.
pub async fn event_series(
    State(st): State<AppState>,
    Path((tractor, id)): Path<(String, String)>,
) -> Response {
    let Some(f) = fleet(&st) else {
        return not_found().await;
    };
    let Ok(id) = id.parse::<u64>() else {
        return text(
            StatusCode::BAD_REQUEST,
            format!("event {id:?}: not an event number\n"),
        );
    };
    if let Err(e) = rollwatch_io::config::check_key_name(&tractor) {
        return text(StatusCode::BAD_REQUEST, format!("tractor {e}\n"));
    }
    let Some(session) = f.session.get().cloned() else {
        return text(
            StatusCode::SERVICE_UNAVAILABLE,
            "the office has not reached the fleet's router yet\n".into(),
        );
    };
    let fleet_name = f.fleet.clone();
    let busy = f.fetching.fetch_add(1, Ordering::Relaxed) >= EVENT_FETCHES;
    // Given back when dropped: at the refusal, or when the fetch ends however it ends.
    let place = StreamSlot(f.fetching.clone());
    if busy {
        st.counters.streams_refused.fetch_add(1, Ordering::Relaxed);
        return text(
            StatusCode::SERVICE_UNAVAILABLE,
            format!("{EVENT_FETCHES} events are being fetched already: try again\n"),
        );
    }
    let got = tokio::task::spawn_blocking(move || {
        let _place = place;
        fetch_event(&session, &fleet_name, &tractor, id)
    })
    .await;
    match got {
        Ok(Ok(v)) => json(v.to_string()),
        Ok(Err(EventError::Name(e))) => text(StatusCode::BAD_REQUEST, format!("tractor {e}\n")),
        Ok(Err(EventError::NoAnswer(e))) => text(StatusCode::GATEWAY_TIMEOUT, format!("{e}\n")),
        Ok(Err(EventError::Refused(e))) => text(StatusCode::NOT_FOUND, format!("{e}\n")),
        Ok(Err(EventError::TooLarge(n))) => text(
            StatusCode::BAD_GATEWAY,
            format!("an event of {n} bytes: more than the office fetches ({EVENT_MAX_BYTES})\n"),
        ),
        Ok(Err(EventError::Bad(e))) => text(StatusCode::BAD_GATEWAY, format!("{e}\n")),
        Err(e) => text(StatusCode::INTERNAL_SERVER_ERROR, format!("{e}\n")),
    }
}
