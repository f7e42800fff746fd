//! The operator display's view: state fed with status samples and the envelope, and a
//! ratatui rendering of it. Pure (time passed in, no terminal, no iceoryx2), so tests and
//! screenshots render it into a `TestBackend`; `terminal` is the
//! adapter around it.

use std::collections::VecDeque;

use ratatui::Frame;
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Circle, Points};
use ratatui::widgets::{Block, Borders, Paragraph};

use rollwatch_core::envelope::Envelope;
use rollwatch_core::monitor::Level;
use rollwatch_core::status::{StabilityStatus, daemon_flags};
use rollwatch_ipc::guard::{Distrust, Guard};

/// What the band shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Band {
    Waiting,
    Ok,
    Caution,
    Warning,
    Danger,
    Fault,
    /// The daemon does not know the attitude yet (start-up): never OK, no values.
    Settling,
}

impl Band {
    pub fn word(self) -> &'static str {
        match self {
            Band::Waiting => "WAITING",
            Band::Ok => "OK",
            Band::Caution => "CAUTION",
            Band::Warning => "WARNING",
            Band::Danger => "DANGER",
            Band::Fault => "FAULT",
            Band::Settling => "SETTLING",
        }
    }

    fn of_level(l: u8) -> Band {
        match Level::from_u8(l) {
            Level::Ok => Band::Ok,
            Level::Caution => Band::Caution,
            Level::Warning => Band::Warning,
            Level::Danger => Band::Danger,
            Level::Fault => Band::Fault,
            Level::Settling => Band::Settling,
        }
    }
}

/// Display settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisplayConfig {
    /// A status older than this (on the monotonic clock): the daemon is quiet, show
    /// FAULT and grey the values.
    pub stale_ns: i64,
    /// NO_COLOR: bold/inverse instead of colours.
    pub monochrome: bool,
    /// How long an acknowledge silences CAUTION/WARNING alarms.
    pub ack_ns: i64,
    /// Believe a status only from a publisher shown to be rollwatchd
    /// ([`DisplayState::publisher_is`]): the terminal display does; a view fed by hand
    /// (tests, screenshots) need not.
    pub require_identity: bool,
}

/// The smallest terminal the whole screen fits; below it only the band and a note.
pub const MIN_SIZE: (u16, u16) = (80, 24);

impl Default for DisplayConfig {
    fn default() -> Self {
        DisplayConfig {
            stale_ns: 1_000_000_000,
            monochrome: false,
            ack_ns: 60_000_000_000,
            require_identity: false,
        }
    }
}

/// What the adapter must do after feeding a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Alarm {
    /// Ring the bell / run the alarm command.
    pub sound: bool,
}

/// Everything the display shows. Times are the display's CLOCK_MONOTONIC, ns.
pub struct DisplayState {
    pub cfg: DisplayConfig,
    /// The stream's trust: freshness, one publisher, contiguous sequence.
    guard: Guard,
    envelope: Option<Envelope>,
    trail: VecDeque<(f64, f64, i64)>,
    /// (time, level) of the last 60 s, one entry per second.
    history: VecDeque<(i64, Band)>,
    acked_until_ns: i64,
    last_band: Band,
    /// Implement names by envelope index (0 = none), from the configuration: shown
    /// when the envelope blob (which carries the name) has not arrived.
    implement_names: Vec<String>,
    /// The daemon's answer to the last "cancel the call for help" (the `a` key).
    pub cancel_answer: Option<String>,
}

/// The overturn alarm as a believed status says it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OverturnAlarm {
    /// Help is called in this many seconds unless cancelled.
    Counting(u32),
    Raised,
    Cancelled,
    /// Overturned, no countdown (it ended, or the daemon's alarm is idle).
    Overturned,
}

/// The flags worth a line on the screen (everything but the heartbeat marker).
/// "hitch 40 % · fill 80 %", with "?" for a part the envelope needs but the daemon does
/// not know (it assumes the worst); `None` when the status says nothing of a state.
fn implement_state_words(s: &StabilityStatus) -> Option<String> {
    use rollwatch_core::estimator::flags as ef;
    let part = |name: &str, v: f64, unknown: bool| {
        if v.is_finite() {
            Some(format!("{name} {v:.0} %"))
        } else if unknown {
            Some(format!("{name} ?"))
        } else {
            None
        }
    };
    let parts: Vec<String> = [
        part("hitch", s.hitch_pct, s.flags & ef::HITCH_UNKNOWN != 0),
        part("fill", s.fill_pct, s.flags & ef::FILL_UNKNOWN != 0),
    ]
    .into_iter()
    .flatten()
    .collect();
    (!parts.is_empty()).then(|| parts.join(" · "))
}

/// The flags' lines in a box `width` wide and `height` high that also holds `values`
/// rows: one flag a line while that fits beside the values that must stay (four), else
/// packed, comma-separated, as many a line as fit; a flag wider than the box is wrapped
/// at a space rather than cut.
fn fit_flags(words: &[String], width: usize, height: usize, values: usize) -> Vec<String> {
    let must_stay = values.min(4);
    if words.len() + must_stay < height && words.iter().all(|w| w.chars().count() <= width) {
        return words.to_vec();
    }
    let mut lines: Vec<String> = Vec::new();
    let mut cur = String::new();
    for (i, w) in words.iter().enumerate() {
        let piece = if i + 1 < words.len() {
            format!("{w},")
        } else {
            w.clone()
        };
        // A flag stays whole on a line; only one wider than the box is broken at spaces.
        let parts: Vec<&str> = if piece.chars().count() > width {
            piece.split(' ').collect()
        } else {
            vec![piece.as_str()]
        };
        for part in parts {
            let need = cur.chars().count() + usize::from(!cur.is_empty()) + part.chars().count();
            if !cur.is_empty() && need > width {
                lines.push(std::mem::take(&mut cur));
            }
            if !cur.is_empty() {
                cur.push(' ');
            }
            cur.push_str(part);
        }
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    lines
}

fn flag_words(flags: u32) -> Vec<&'static str> {
    rollwatch_core::status::flag_words(flags & !daemon_flags::HEARTBEAT)
}

impl DisplayState {
    pub fn new(cfg: DisplayConfig) -> DisplayState {
        DisplayState {
            cfg,
            guard: if cfg.require_identity {
                Guard::new(cfg.stale_ns).requiring_identity()
            } else {
                Guard::new(cfg.stale_ns)
            },
            envelope: None,
            trail: VecDeque::new(),
            history: VecDeque::new(),
            acked_until_ns: 0,
            cancel_answer: None,
            last_band: Band::Waiting,
            implement_names: vec!["none".into()],
        }
    }

    /// The implements by envelope index, "none" first, as the configuration lists them.
    pub fn set_implement_names(&mut self, names: Vec<String>) {
        self.implement_names = names;
    }

    pub fn set_envelope(&mut self, e: Envelope) {
        self.envelope = Some(e);
    }

    /// No envelope to draw (a new connection, until its daemon's envelope comes).
    pub fn clear_envelope(&mut self) {
        self.envelope = None;
    }

    /// A (new) connection to the status service, which admits `max_publishers`.
    pub fn connected(&mut self, max_publishers: usize) {
        self.guard.connected(max_publishers);
    }

    /// What the publisher `from` was found to be (see `Guard::publisher_is`).
    pub fn publisher_is(&mut self, from: u128, found: rollwatch_ipc::guard::PublisherIdentity) {
        self.guard.publisher_is(from, found);
    }

    /// Whether publisher `from`, whose samples name `pid`, has been looked up.
    pub fn knows_publisher(&self, from: u128, pid: u32) -> bool {
        self.guard.knows_publisher(from, pid)
    }

    /// Why the newest status is not to be believed at `now` (stale, foreign, a gap), or
    /// `None` when it is.
    pub fn distrust(&self, now_ns: i64) -> Option<Distrust> {
        self.guard.judge(now_ns).err()
    }

    /// The daemon's status is not to be believed (or was never seen) at `now`.
    pub fn stale(&self, now_ns: i64) -> bool {
        self.distrust(now_ns).is_some()
    }

    pub fn band(&self, now_ns: i64) -> Band {
        match self.guard.judge(now_ns) {
            Err(Distrust::NoData) => Band::Waiting,
            Err(_) => Band::Fault,
            Ok(s) => Band::of_level(s.level),
        }
    }

    /// Feeds one status received at `now` from publisher `from`; says whether to sound
    /// the alarm.
    pub fn handle_status(&mut self, s: StabilityStatus, from: u128, now_ns: i64) -> Alarm {
        self.guard.receive(from, &s);
        if s.beta_eff_deg.is_finite() && s.sigma_eff_deg.is_finite() {
            self.trail
                .push_back((s.sigma_eff_deg, s.beta_eff_deg, now_ns));
        }
        while self
            .trail
            .front()
            .is_some_and(|t| now_ns - t.2 > 3_000_000_000)
        {
            self.trail.pop_front();
        }
        self.tick(now_ns)
    }

    /// Time passes (no sample): updates history and the alarm edge.
    pub fn tick(&mut self, now_ns: i64) -> Alarm {
        let band = self.band(now_ns);
        if self
            .history
            .back()
            .is_none_or(|(t, _)| now_ns - t >= 1_000_000_000)
        {
            self.history.push_back((now_ns, band));
        } else if let Some(last) = self.history.back_mut() {
            // The worst band of each second is kept.
            if rank(band) > rank(last.1) {
                last.1 = band;
            }
        }
        while self.history.len() > 60 {
            self.history.pop_front();
        }
        let rising = rank(band) > rank(self.last_band);
        self.last_band = band;
        let sound = rising
            && match band {
                Band::Danger => true,
                Band::Warning | Band::Caution => {
                    band == Band::Warning && now_ns >= self.acked_until_ns
                }
                _ => false,
            };
        Alarm { sound }
    }

    /// The overturn alarm of the newest believed status (`None`: not overturned, or
    /// nothing believed).
    pub fn overturn_alarm(&self, now_ns: i64) -> Option<OverturnAlarm> {
        let s = self.guard.judge(now_ns).ok()?;
        if s.flags & rollwatch_core::status::daemon_flags::OVERTURNED == 0 {
            return None;
        }
        Some(match s.alarm_state {
            1 => OverturnAlarm::Counting(s.alarm_remaining_ms.div_ceil(1000)),
            2 => OverturnAlarm::Raised,
            3 => OverturnAlarm::Cancelled,
            _ => OverturnAlarm::Overturned,
        })
    }

    /// The operator acknowledges: CAUTION/WARNING alarms are silenced for a while; DANGER
    /// never is.
    pub fn acknowledge(&mut self, now_ns: i64) {
        self.acked_until_ns = now_ns + self.cfg.ack_ns;
    }

    pub fn acknowledged(&self, now_ns: i64) -> bool {
        now_ns < self.acked_until_ns
    }

    fn style_of(&self, band: Band) -> Style {
        if self.cfg.monochrome {
            return match band {
                Band::Ok | Band::Waiting | Band::Settling => {
                    Style::default().add_modifier(Modifier::BOLD)
                }
                Band::Fault => {
                    Style::default().add_modifier(Modifier::REVERSED | Modifier::SLOW_BLINK)
                }
                _ => Style::default().add_modifier(Modifier::REVERSED | Modifier::BOLD),
            };
        }
        let (bg, fg) = match band {
            Band::Waiting => (Color::DarkGray, Color::White),
            Band::Ok => (Color::Green, Color::Black),
            Band::Caution => (Color::Yellow, Color::Black),
            Band::Warning => (Color::Rgb(255, 140, 0), Color::Black),
            Band::Danger => (Color::Red, Color::White),
            Band::Fault => (Color::Magenta, Color::White),
            Band::Settling => (Color::Blue, Color::White),
        };
        Style::default().bg(bg).fg(fg).add_modifier(Modifier::BOLD)
    }

    /// Renders the whole screen.
    pub fn render(&self, f: &mut Frame, now_ns: i64) {
        let area = f.area();
        let band = self.band(now_ns);
        if area.width < MIN_SIZE.0 || area.height < MIN_SIZE.1 {
            // Never a truncated screen: the level, and what is missing.
            let rows = Layout::default()
                .direction(Direction::Vertical)
                .constraints([Constraint::Min(1), Constraint::Length(2)])
                .split(area);
            self.render_band(f, rows[0], band, now_ns);
            let note = format!(
                "terminal {}×{}: too small for the display ({}×{} needed)",
                area.width, area.height, MIN_SIZE.0, MIN_SIZE.1
            );
            f.render_widget(
                Paragraph::new(vec![Line::from(note), Line::from(self.margin_line(now_ns))])
                    .wrap(ratatui::widgets::Wrap { trim: true }),
                rows[1],
            );
            return;
        }
        let big = area.height >= 30;
        let rows = Layout::default()
            .direction(Direction::Vertical)
            .constraints([
                Constraint::Length(if big { 7 } else { 5 }),
                Constraint::Min(10),
                Constraint::Length(if big { 5 } else { 4 }),
                Constraint::Length(1),
            ])
            .split(area);
        self.render_band(f, rows[0], band, now_ns);
        let mid = Layout::default()
            .direction(Direction::Horizontal)
            .constraints([Constraint::Percentage(45), Constraint::Percentage(55)])
            .split(rows[1]);
        self.render_values(f, mid[0], now_ns);
        self.render_polar(f, mid[1], now_ns);
        self.render_history(f, rows[2]);
        let footer = Line::from(vec![
            Span::styled(" q ", Style::default().add_modifier(Modifier::REVERSED)),
            Span::raw(" quit   "),
            Span::styled(" a ", Style::default().add_modifier(Modifier::REVERSED)),
            Span::raw(
                " acknowledge (silences CAUTION/WARNING alarms, never DANGER; cancels a call for help)",
            ),
        ]);
        f.render_widget(Paragraph::new(footer), rows[3]);
    }

    fn render_band(&self, f: &mut Frame, area: Rect, band: Band, now_ns: i64) {
        let style = self.style_of(band);
        let overturn = self.overturn_alarm(now_ns);
        let word = if band == Band::Waiting {
            "WAITING FOR ROLLWATCHD".to_string()
        } else if overturn.is_some() {
            "OVERTURNED".to_string()
        } else {
            band.word().to_string()
        };
        let mut lines: Vec<Line> = Vec::new();
        let mut glyph_rows = big_text(&word, area.width.saturating_sub(2) as usize);
        // The countdown of a call for help is never cut off by the big letters.
        if overturn.is_some_and(|o| o != OverturnAlarm::Overturned)
            && glyph_rows.len() + 2 > area.height as usize
        {
            glyph_rows = vec![word.clone()];
        }
        let pad = area.height.saturating_sub(glyph_rows.len() as u16) / 2;
        for _ in 0..pad {
            lines.push(Line::from(""));
        }
        for r in glyph_rows {
            lines.push(Line::from(r));
        }
        if band == Band::Fault {
            // A distinct pattern: hatch the empty lines.
            for l in lines.iter_mut() {
                if l.width() == 0 {
                    *l = Line::from("/ ".repeat(area.width as usize / 2));
                }
            }
        }
        if band == Band::Settling {
            lines.push(Line::from(
                "measuring the slope: not known yet — keep the tractor still",
            ));
        }
        if self.acknowledged(now_ns) && matches!(band, Band::Caution | Band::Warning) {
            lines.push(Line::from("(alarm acknowledged)"));
        }
        match overturn {
            Some(OverturnAlarm::Counting(s)) => lines.push(Line::from(format!(
                "calling for help in {s} s — press a to cancel"
            ))),
            Some(OverturnAlarm::Raised) => {
                lines.push(Line::from("help has been called — press a if you are fine"))
            }
            Some(OverturnAlarm::Cancelled) => {
                lines.push(Line::from("the call for help was cancelled"))
            }
            Some(OverturnAlarm::Overturned) | None => {}
        }
        if overturn.is_some() {
            if let Some(a) = &self.cancel_answer {
                lines.push(Line::from(a.clone()));
            }
        }
        let p = Paragraph::new(lines)
            .style(style)
            .alignment(ratatui::layout::Alignment::Center);
        f.render_widget(p, area);
    }

    fn render_values(&self, f: &mut Frame, area: Rect, now_ns: i64) {
        let stale = self.stale(now_ns);
        let dim = if stale {
            Style::default()
                .fg(Color::DarkGray)
                .add_modifier(Modifier::CROSSED_OUT)
        } else {
            Style::default()
        };
        let (inner_w, inner_h) = (
            usize::from(area.width.saturating_sub(2)),
            usize::from(area.height.saturating_sub(2)),
        );
        // Narrow (80 columns): short labels before anything is cut.
        let narrow = inner_w < 17 + 26;
        let label_w = if narrow { 11 } else { 17 };
        let label = |long: &'static str, short: &'static str| if narrow { short } else { long };
        let mut lines = Vec::new();
        let num = |v: f64, p: usize| {
            if v.is_finite() {
                format!("{v:.p$}")
            } else {
                "—".to_string()
            }
        };
        match self.guard.newest() {
            None => lines.push(Line::from("waiting for rollwatchd …")),
            Some(s) => {
                let pct = s.beta_deg.to_radians().tan() * 100.0;
                let row = |k: &str, v: String| {
                    Line::from(vec![
                        Span::raw(format!("{k:<label_w$}")),
                        Span::styled(v, dim.add_modifier(Modifier::BOLD)),
                    ])
                };
                // (what may go first when the box is short: higher goes first, 0 never)
                let mut rows: Vec<(u8, Line)> = Vec::new();
                rows.push((
                    0,
                    row(
                        label("margin to lift", "margin"),
                        format!("{} °", num(s.margin1_deg, 1)),
                    ),
                ));
                rows.push((
                    0,
                    row(
                        "slope",
                        format!("{} °  ({} %)", num(s.beta_deg, 1), num(pct, 0)),
                    ),
                ));
                rows.push((
                    3,
                    row(
                        label("orientation σ", "σ"),
                        format!("{} °", num(s.sigma_deg, 0)),
                    ),
                ));
                // The body's roll on its tyres the slope above has had taken out.
                if s.tyre_roll_deg.is_finite() {
                    rows.push((
                        6,
                        row(
                            "tyre roll",
                            format!("{} ° taken out", num(s.tyre_roll_deg, 1)),
                        ),
                    ));
                }
                rows.push((
                    5,
                    row(
                        label("effective slope", "eff. slope"),
                        format!(
                            "{} ° at σ {} °",
                            num(s.beta_eff_deg, 1),
                            num(s.sigma_eff_deg, 0)
                        ),
                    ),
                ));
                rows.push((
                    2,
                    row(
                        label("time to limit", "to limit"),
                        rollwatch_core::status::time_to_limit_words(s.time_to_limit_s),
                    ),
                ));
                rows.push((8, row("heading", format!("{} °", num(s.heading_deg, 0)))));
                rows.push((
                    7,
                    row("speed", format!("{} km/h", num(s.speed_mps * 3.6, 1))),
                ));
                let (imp, mismatch) = self.implement_of(s);
                rows.push((
                    0,
                    row(
                        label("implement/model", "implement"),
                        format!("{imp} / {}", s.model as char),
                    ),
                ));
                if let Some(state) = implement_state_words(s) {
                    rows.push((0, row(label("implement state", "state"), state)));
                }
                // The status's own age (monotonic) plus its slope's age at the daemon;
                // a negative age is another clock's, shown as such, never as fresh.
                let age_ms = self.guard.age_ms(now_ns).unwrap_or(0);
                let data_age = if s.data_age_ms == u32::MAX || age_ms < 0 {
                    age_ms
                } else {
                    age_ms + i64::from(s.data_age_ms)
                };
                rows.push((4, row("data age", format!("{data_age} ms"))));
                let mut words: Vec<String> =
                    flag_words(s.flags).into_iter().map(String::from).collect();
                if let Some(d) = self.distrust(now_ns) {
                    words.insert(0, d.words());
                }
                if mismatch {
                    words.push("IMPLEMENT NOT IN THIS CONFIGURATION (the daemon's differs)".into());
                }
                // Never a flag dropped: one a line while they fit, else packed; values of
                // the least use give way first.
                let flag_lines = fit_flags(&words, inner_w, inner_h, rows.len());
                let room = inner_h.saturating_sub(flag_lines.len());
                let blank = !flag_lines.is_empty() && rows.len() < room;
                let mut keep = rows.len();
                while keep > room.saturating_sub(usize::from(blank)) {
                    // Drop the row most willing to go (highest number; 0 stays).
                    match rows
                        .iter()
                        .enumerate()
                        .filter(|(_, (p, _))| *p > 0)
                        .max_by_key(|(_, (p, _))| *p)
                    {
                        Some((i, _)) => {
                            rows.remove(i);
                            keep -= 1;
                        }
                        None => break,
                    }
                }
                lines.extend(rows.into_iter().map(|(_, l)| l));
                if blank {
                    lines.push(Line::from(""));
                }
                for w in flag_lines {
                    lines.push(Line::from(Span::styled(
                        w,
                        Style::default().fg(Color::Red).add_modifier(Modifier::BOLD),
                    )));
                }
            }
        }
        f.render_widget(
            Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(" status ")),
            area,
        );
    }

    fn render_polar(&self, f: &mut Frame, area: Rect, now_ns: i64) {
        let r = 60.0;
        let stale = self.stale(now_ns);
        let env = self.envelope.as_ref();
        // A stateful implement's envelope is the daemon's at the state it last sent.
        // The longest title that fits the box: shortened, never cut.
        let fits = usize::from(area.width.saturating_sub(2));
        let titles: Vec<String> = match env.and_then(|e| e.meta.state) {
            Some(st) => vec![
                format!(
                    " rollover chart at hitch {:.0} %, fill {:.0} % (uphill from the seat) ",
                    st.hitch_pct, st.fill_pct
                ),
                format!(
                    " chart at hitch {:.0} %, fill {:.0} % ",
                    st.hitch_pct, st.fill_pct
                ),
                format!(" hitch {:.0} %, fill {:.0} % ", st.hitch_pct, st.fill_pct),
            ],
            None => vec![
                " rollover chart: uphill as seen from the seat ".to_string(),
                " rollover chart (uphill from the seat) ".to_string(),
                " rollover chart ".to_string(),
            ],
        };
        let title = titles
            .iter()
            .find(|t| t.chars().count() <= fits)
            .unwrap_or(&titles[titles.len() - 1])
            .clone();
        let last = self.guard.newest().copied();
        let trail: Vec<(f64, f64)> = self.trail.iter().map(|(s, b, _)| polar(*s, *b)).collect();
        // The chart's x units a character cell spans (its bounds over the inner width).
        let per_char = 2.0 * r * 1.1 / f64::from(area.width.saturating_sub(2).max(1));
        let canvas = Canvas::default()
            // The curves' key in the bottom border: inside the chart it took the row of
            // "rear uphill" at 24 rows.
            .block(
                Block::default()
                    .borders(Borders::ALL)
                    .title(title)
                    .title_bottom(Line::from(vec![
                        Span::styled(" red", Style::default().fg(Color::Red)),
                        Span::raw(": 1st wheel lifts  "),
                        Span::styled("blue", Style::default().fg(Color::Blue)),
                        Span::raw(": 2nd "),
                    ])),
            )
            .marker(Marker::Braille)
            .x_bounds([-r * 1.1, r * 1.1])
            .y_bounds([-r * 1.1, r * 1.1])
            .paint(move |ctx| {
                for ring in [20.0, 40.0, 60.0] {
                    ctx.draw(&Circle {
                        x: 0.0,
                        y: 0.0,
                        radius: ring,
                        color: Color::DarkGray,
                    });
                }
                if let Some(e) = env {
                    let b2: Vec<(f64, f64)> = e
                        .nodes()
                        .step_by(5)
                        .map(|(s, n)| polar(s, n.beta2_deg.min(r)))
                        .collect();
                    let b1: Vec<(f64, f64)> = e
                        .nodes()
                        .step_by(5)
                        .map(|(s, n)| polar(s, n.beta1_deg.min(r)))
                        .collect();
                    ctx.draw(&Points {
                        coords: &b2,
                        color: Color::Blue,
                    });
                    ctx.draw(&Points {
                        coords: &b1,
                        color: Color::Red,
                    });
                }
                if let Some(s) = last {
                    // The safe-heading ring: turning k·5° makes σ = σ + k·5°.
                    if s.sigma_deg.is_finite() {
                        let bits = u128::from(s.unsafe_sectors[0])
                            | (u128::from(s.unsafe_sectors[1]) << 32)
                            | (u128::from(s.unsafe_sectors[2]) << 64);
                        for k in 0..72 {
                            let (x, y) = polar(s.sigma_deg + 5.0 * k as f64, r * 1.05);
                            let c = if bits & (1 << k) != 0 {
                                Color::Red
                            } else {
                                Color::Green
                            };
                            ctx.draw(&Points {
                                coords: &[(x, y)],
                                color: c,
                            });
                        }
                    }
                    ctx.draw(&Points {
                        coords: &trail,
                        color: Color::Yellow,
                    });
                    if s.beta_eff_deg.is_finite() && s.sigma_eff_deg.is_finite() && !stale {
                        let (x, y) = polar(s.sigma_eff_deg, s.beta_eff_deg.min(r));
                        ctx.draw(&Circle {
                            x,
                            y,
                            radius: 2.0,
                            color: Color::White,
                        });
                        ctx.print(x + 3.0, y, Line::from("you"));
                    }
                }
                // Where uphill is, in words, and the slope rings' scale.
                ctx.print(-9.0, r * 1.04, Line::from("front uphill"));
                ctx.print(-9.0, -r * 1.08, Line::from("rear uphill"));
                ctx.print(-r * 1.08, 3.0, Line::from("left"));
                ctx.print(-r * 1.08, -3.0, Line::from("uphill"));
                // Ending at the right edge whatever the width (at 80 columns a start at
                // 0.9 r cut "uphill" to "uphil").
                let right_start = |text: &str| r * 1.1 - text.chars().count() as f64 * per_char;
                ctx.print(right_start("right"), 3.0, Line::from("right"));
                ctx.print(right_start("uphill"), -3.0, Line::from("uphill"));
                for ring in [20.0, 40.0] {
                    ctx.print(1.0, ring + 1.0, Line::from(format!("{ring:.0}°")));
                }
            });
        f.render_widget(canvas, area);
    }

    /// The name of the implement at envelope `index`: the configuration's (the daemon
    /// finds the same configuration), else the envelope blob's, else its number.
    /// The implement a status is on, named as the daemon names it, and whether this
    /// display's configuration disagrees (it has another implement, or none, at that
    /// index). The status's `implement_id` decides: the envelope blob's name if it has that
    /// id, else this configuration's name with that id, else the bare index.
    fn implement_of(&self, s: &StabilityStatus) -> (String, bool) {
        use rollwatch_core::status::implement_id;
        let is_it = |name: &str| implement_id(Some(name)) == s.implement_id;
        let own = self.implement_names.get(usize::from(s.implement));
        let mismatch = !own.is_some_and(|n| is_it(n));
        let blob = self
            .envelope
            .as_ref()
            .map(|e| e.meta.implement.clone().unwrap_or_else(|| "none".into()))
            .filter(|n| is_it(n));
        let name = blob
            .or_else(|| self.implement_names.iter().find(|n| is_it(n)).cloned())
            .unwrap_or_else(|| format!("#{}", s.implement));
        (name, mismatch)
    }

    /// "margin to lift 12.3 °" (or why there is none), for the small-terminal note.
    fn margin_line(&self, now_ns: i64) -> String {
        match (self.guard.judge(now_ns), self.guard.newest()) {
            (Ok(s), _) if s.margin1_deg.is_finite() => {
                format!("margin to lift {:.1} °", s.margin1_deg)
            }
            (Err(d), _) => d.words(),
            _ => "no margin".into(),
        }
    }

    /// The last 60 s, one column per second over the whole width (the newest on the
    /// right), a mark per level that reads without colour too, and a time axis.
    fn render_history(&self, f: &mut Frame, area: Rect) {
        let w = area.width.saturating_sub(2) as usize;
        let bars = area.height.saturating_sub(3).max(1) as usize;
        let now = self.history.back().map(|(t, _)| *t);
        // Cell x shows the second that many seconds before the newest.
        let band_at = |x: usize| -> Option<Band> {
            let ago = 59 - (x * 60 / w.max(1)).min(59);
            let t_newest = now?;
            // The entry that covers that second (entries start a second apart; a gap of
            // more than a second shows as no data).
            self.history
                .iter()
                .rev()
                .map(|(t, b)| ((t_newest - t) / 1_000_000_000, *b))
                .find(|(age, _)| *age >= ago as i64)
                .filter(|(age, _)| age - ago as i64 <= 1)
                .map(|(_, b)| b)
        };
        let mark = |b: Band| match b {
            Band::Waiting => ' ',
            Band::Ok => '▁',
            Band::Caution => '▄',
            Band::Warning => '▆',
            Band::Danger => '█',
            Band::Fault => '╳',
            Band::Settling => '░',
        };
        let mut lines = Vec::new();
        for _ in 0..bars {
            let spans: Vec<Span> = (0..w)
                .map(|x| match band_at(x) {
                    Some(b) => {
                        let style = if self.cfg.monochrome {
                            Style::default().add_modifier(Modifier::BOLD)
                        } else {
                            let bg = self.style_of(b).bg.unwrap_or(Color::Reset);
                            Style::default().fg(bg)
                        };
                        Span::styled(mark(b).to_string(), style)
                    }
                    None => Span::raw(" "),
                })
                .collect();
            lines.push(Line::from(spans));
        }
        // The axis: −60 s on the left, now on the right.
        let mut axis = vec![' '; w];
        for (frac, label) in [
            (0.0, "-60 s"),
            (0.25, "-45 s"),
            (0.5, "-30 s"),
            (0.75, "-15 s"),
        ] {
            let at = (frac * w as f64) as usize;
            for (i, c) in label.chars().enumerate() {
                if at + i < w {
                    axis[at + i] = c;
                }
            }
        }
        for (i, c) in "now".chars().rev().enumerate() {
            if i < w {
                axis[w - 1 - i] = c;
            }
        }
        lines.push(
            Line::from(axis.into_iter().collect::<String>())
                .style(Style::default().fg(Color::DarkGray)),
        );
        f.render_widget(
            Paragraph::new(lines).block(
                Block::default().borders(Borders::ALL).title(
                    " last 60 s: ▁ OK  ▄ CAUTION  ▆ WARNING  █ DANGER  ╳ FAULT  ░ SETTLING ",
                ),
            ),
            area,
        );
    }
}

fn rank(b: Band) -> u8 {
    match b {
        Band::Waiting | Band::Ok => 0,
        Band::Caution => 1,
        Band::Warning => 2,
        Band::Danger => 3,
        Band::Fault | Band::Settling => 4,
    }
}

/// Chart coordinates of (σ, β) as the driver sees the slope: the tractor's front up,
/// its left on the left — σ = +90° (left side uphill) is drawn on the left.
fn polar(sigma_deg: f64, beta_deg: f64) -> (f64, f64) {
    let s = sigma_deg.to_radians();
    (-beta_deg * s.sin(), beta_deg * s.cos())
}

/// A five-row block font for the band word, shrunk to plain text when too wide.
pub fn big_text(word: &str, width: usize) -> Vec<String> {
    fn glyph(c: char) -> [&'static str; 5] {
        match c {
            'A' => [" ### ", "#   #", "#####", "#   #", "#   #"],
            'C' => [" ####", "#    ", "#    ", "#    ", " ####"],
            'D' => ["#### ", "#   #", "#   #", "#   #", "#### "],
            'E' => ["#####", "#    ", "#### ", "#    ", "#####"],
            'F' => ["#####", "#    ", "#### ", "#    ", "#    "],
            'G' => [" ####", "#    ", "#  ##", "#   #", " ####"],
            'H' => ["#   #", "#   #", "#####", "#   #", "#   #"],
            'I' => ["#####", "  #  ", "  #  ", "  #  ", "#####"],
            'K' => ["#   #", "#  # ", "###  ", "#  # ", "#   #"],
            'L' => ["#    ", "#    ", "#    ", "#    ", "#####"],
            'N' => ["#   #", "##  #", "# # #", "#  ##", "#   #"],
            'O' => [" ### ", "#   #", "#   #", "#   #", " ### "],
            'R' => ["#### ", "#   #", "#### ", "#  # ", "#   #"],
            'S' => [" ####", "#    ", " ### ", "    #", "#### "],
            'T' => ["#####", "  #  ", "  #  ", "  #  ", "  #  "],
            'U' => ["#   #", "#   #", "#   #", "#   #", " ### "],
            'V' => ["#   #", "#   #", "#   #", " # # ", "  #  "],
            'W' => ["#   #", "#   #", "# # #", "## ##", "#   #"],
            _ => ["     ", "     ", "     ", "     ", "     "],
        }
    }
    debug_assert!(
        word.chars().all(|c| c == ' ' || glyph(c) != glyph('?')),
        "no glyph for a letter of {word:?}"
    );
    let needed = word.chars().count() * 6;
    if needed > width || word.contains(' ') {
        return vec![word.to_string()];
    }
    (0..5)
        .map(|r| {
            word.chars()
                .map(|c| glyph(c)[r].replace('#', "█"))
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect()
}
