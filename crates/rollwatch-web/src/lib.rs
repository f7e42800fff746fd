//! rollwatch in a web page: `rollwatch-web` serves the cab page (a tablet or a phone on
//! the cab's mount) from the tractor, fed by the local daemon with the client's trust
//! rules; with `--fleet`, the office page from the fleet's Zenoh key space (the office
//! code of rollwatch-fleet). Pure parts: what the streams carry (`cab_stream`,
//! `office_json`), the envelope for the page (`envelope_json`), who may see it
//! (`access`); adapters: the reader threads (`daemon_reader`, `fleet_reader`), HTTP
//! (`server`, `office_routes`, put together in `routes`; axum), what the readers hand
//! it (`snapshot`), HTTPS (`tls`, rustls), the built-in files
//! (`assets`) and the command line (`cli`). docs/web.md.

pub mod access;
pub mod assets;
pub mod cab_stream;
pub mod cli;
pub mod daemon_reader;
pub mod envelope_json;
pub mod fleet_reader;
pub mod office_json;
pub mod office_routes;
pub mod routes;
pub mod server;
pub mod snapshot;
pub mod tls;
