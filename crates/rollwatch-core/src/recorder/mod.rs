//! The event recorder's pure parts: the record and its framing on disk (`record`), the
//! ring of the last `pre_s` in memory fixed at start (`ring`), when an event opens and
//! closes (`events`), when the pipeline's state is kept (`state_clock`) and an event's
//! records replayed through the core (`reproduce`). The files, the thread that writes
//! them and the tools are the adapters' (`rollwatch_io::event_file`, `rollwatchd`,
//! `rollwatch events`).

pub mod events;
pub mod record;
pub mod reproduce;
pub mod ring;
pub mod state_clock;
