//! rollwatch in a web page: `rollwatch-web` serves the cab page (a tablet or a phone on
//! the cab's mount) from the tractor, fed by the local daemon with the client's trust
//! rules. Pure parts: what the stream carries (`cab_stream`), the envelope for the page
//! (`envelope_json`), who may see it (`access`); adapters: the daemon's reader thread
//! (`daemon_reader`), HTTP (`server`, axum), HTTPS (`tls`, rustls), the built-in files
//! (`assets`) and the command line (`cli`). docs/web.md.

pub mod access;
pub mod assets;
pub mod cab_stream;
pub mod cli;
pub mod daemon_reader;
pub mod envelope_json;
pub mod server;
pub mod tls;
