//! `rollwatch fleet`'s screen, from a [`FleetView`] alone (so the README's screenshot
//! is the real view): one row per tractor, the incidents below, and an overturn or a
//! tractor lost in DANGER as a full-width alarm that stays until acknowledged (`a`).
//! Here, not in rollwatch-fleet, so that the fleet's crate links no terminal (the web
//! office uses it too).

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Cell, Paragraph, Row, Table};

use std::time::{Duration, Instant};

use rollwatch_fleet::link::LinkError;
use rollwatch_fleet::office::{FleetView, Notice};
use rollwatch_fleet::office_run::{Inputs, Office, OfficeOptions, Out, run_alarm_command};
use rollwatch_fleet::office_words::{ago, happening_words, position};
use rollwatch_io::clock::monotonic_ns;

fn level_style(level: &str) -> Style {
    let c = match level {
        "OK" => Color::Green,
        "CAUTION" => Color::Yellow,
        "WARNING" => Color::LightRed,
        "DANGER" => Color::Red,
        _ => Color::Magenta,
    };
    let s = Style::default().fg(c);
    if level == "DANGER" {
        s.add_modifier(Modifier::BOLD)
    } else {
        s
    }
}

fn num(v: Option<f64>, unit: &str) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.1}{unit}"))
}

/// Draws the fleet at `now_mono_ns`.
pub fn render(f: &mut Frame, view: &FleetView, fleet: &str, now_mono_ns: i64) {
    let alarm = view.open_alarm();
    let areas = Layout::vertical([
        Constraint::Length(if alarm.is_some() { 5 } else { 0 }),
        Constraint::Length(view.tractors.len() as u16 + 3),
        Constraint::Min(3),
        Constraint::Length(1),
    ])
    .split(f.area());
    if let Some(a) = alarm {
        let open = view.alarms.iter().filter(|a| !a.acknowledged).count();
        let text = vec![
            Line::from(a.words.to_uppercase()).style(Style::default().add_modifier(Modifier::BOLD)),
            Line::from(format!("at {}", position(a.latitude_deg, a.longitude_deg))),
            Line::from(format!(
                "press a to acknowledge{}",
                if open > 1 {
                    format!(" ({} more open)", open - 1)
                } else {
                    String::new()
                }
            )),
        ];
        f.render_widget(
            Paragraph::new(text)
                .style(Style::default().fg(Color::White).bg(Color::Red))
                .block(Block::default().borders(Borders::ALL).title(" ALARM ")),
            areas[0],
        );
    }
    let header = Row::new([
        "tractor",
        "level",
        "margin",
        "slope",
        "implement",
        "position",
        "last seen",
        "link",
    ])
    .style(Style::default().add_modifier(Modifier::BOLD));
    let rows = view.tractors.values().map(|t| {
        let s = t.status.as_ref();
        let online = t.online(now_mono_ns);
        let seen = t
            .seen_mono_ns
            .map_or_else(|| "never".into(), |x| ago(now_mono_ns - x));
        let implement = s
            .and_then(|s| s.implement.clone())
            .unwrap_or_else(|| "-".into());
        let state = s.map_or(String::new(), |s| match (s.hitch_pct, s.fill_pct) {
            (Some(h), Some(f)) => format!(" h{h:.0}% f{f:.0}%"),
            (Some(h), None) => format!(" h{h:.0}%"),
            (None, Some(f)) => format!(" f{f:.0}%"),
            _ => String::new(),
        });
        Row::new(vec![
            Cell::from(t.name.clone()),
            Cell::from(t.level().to_string()).style(level_style(t.level())),
            Cell::from(num(s.and_then(|s| s.margin_deg), "°")),
            Cell::from(num(s.and_then(|s| s.slope_pct), " %")),
            Cell::from(format!("{implement}{state}")),
            Cell::from(position(
                s.and_then(|s| s.latitude_deg),
                s.and_then(|s| s.longitude_deg),
            )),
            Cell::from(seen),
            Cell::from(if online { "online" } else { "OFFLINE" }).style(if online {
                Style::default()
            } else {
                Style::default().fg(Color::Red)
            }),
        ])
    });
    let widths = [
        Constraint::Length(12),
        Constraint::Length(8),
        Constraint::Length(7),
        Constraint::Length(7),
        Constraint::Length(22),
        Constraint::Length(23),
        Constraint::Length(10),
        Constraint::Length(7),
    ];
    f.render_widget(
        Table::new(rows, widths).header(header).block(
            Block::default()
                .borders(Borders::ALL)
                .title(format!(" fleet {fleet} ")),
        ),
        areas[1],
    );
    let shown = areas[2].height.saturating_sub(2) as usize;
    let incidents: Vec<Line> = view
        .incidents
        .iter()
        .rev()
        .take(shown)
        .map(|i| {
            let t = i.entry.t_unix_ms / 1000;
            let (h, m, s) = ((t / 3600) % 24, (t / 60) % 60, t % 60);
            Line::from(format!(
                "{h:02}:{m:02}:{s:02} UTC  {:<12} {}",
                i.tractor,
                happening_words(&i.entry.what)
            ))
        })
        .collect();
    f.render_widget(
        Paragraph::new(incidents)
            .block(Block::default().borders(Borders::ALL).title(" incidents ")),
        areas[2],
    );
    f.render_widget(Paragraph::new("q quit   a acknowledge the alarm"), areas[3]);
}

/// The office on the terminal until q, `--for` or a signal.
pub fn run_screen(
    opts: &OfficeOptions,
    session: &rollwatch_fleet::office_run::Session,
    inputs: &Inputs,
) -> Result<(), LinkError> {
    use crossterm_keys::*;
    let mut office = Office::new(&opts.fleet);
    let mut terminal = ratatui::try_init().map_err(|e| LinkError(format!("terminal: {e}")))?;
    let started = Instant::now();
    let result = (|| -> std::io::Result<()> {
        while opts.running(started) {
            for o in office.turn(session, inputs) {
                if let Out::Notice(Notice::Alarm(a)) = &o {
                    print!("\x07");
                    if let Some(cmd) = &opts.on_alarm {
                        run_alarm_command(cmd, a);
                    }
                }
            }
            let now = monotonic_ns();
            terminal.draw(|f| render(f, &office.view, &opts.fleet, now))?;
            if event::poll(Duration::from_millis(100))?
                && let Event::Key(k) = event::read()?
            {
                match k.code {
                    KeyCode::Char('q') => return Ok(()),
                    KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => {
                        return Ok(());
                    }
                    KeyCode::Char('a') => {
                        office.view.acknowledge();
                    }
                    _ => {}
                }
            }
        }
        Ok(())
    })();
    ratatui::restore();
    result.map_err(|e| LinkError(format!("terminal: {e}")))
}

mod crossterm_keys {
    pub use ratatui::crossterm::event::{self, Event, KeyCode, KeyModifiers};
}
