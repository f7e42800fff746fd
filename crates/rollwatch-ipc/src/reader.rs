//! A client's connection to the daemon's services: the status (its samples and its
//! event) and the envelope, opened once they exist, opened again after the daemon
//! restarted. What is believed is the guard's business (`guard`).

use iceoryx2::prelude::*;

use crate::daemon_settings::DaemonSettings;
use crate::services::{StatusSample, StatusService};

pub type StatusSubscriber = iceoryx2::port::subscriber::Subscriber<ipc::Service, StatusSample, ()>;
pub type EnvelopeSubscriber = iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8], ()>;
pub type StatusListener = iceoryx2::port::listener::Listener<ipc::Service>;

/// The open services.
pub struct Connection {
    pub status: StatusSubscriber,
    /// Woken on every status (and on a change of level).
    pub listener: StatusListener,
    /// The drawn envelope (the daemon publishes it at start and on every switch).
    pub envelope: Option<EnvelopeSubscriber>,
    /// The status service itself (its publisher's identity, how many it admits).
    pub service: StatusService,
}

/// The daemon's services as `daemon` names them; `None` while they do not exist (no
/// daemon yet, or it restarted and has not made them again).
pub fn connect(node: &Node<ipc::Service>, daemon: &DaemonSettings) -> Option<Connection> {
    let st: ServiceName = daemon.status_service.as_str().try_into().ok()?;
    let en: ServiceName = daemon.envelope_service.as_str().try_into().ok()?;
    let service = node
        .service_builder(&st)
        .publish_subscribe::<StatusSample>()
        .open()
        .ok()?;
    let event = node.service_builder(&st).event().open().ok()?;
    let status = service.subscriber_builder().create().ok()?;
    let listener = event.listener_builder().create().ok()?;
    Some(Connection {
        status,
        listener,
        envelope: open_envelope(node, &en),
        service,
    })
}

fn open_envelope(node: &Node<ipc::Service>, name: &ServiceName) -> Option<EnvelopeSubscriber> {
    node.service_builder(name)
        .publish_subscribe::<[u8]>()
        .open()
        .ok()
        .and_then(|s| s.subscriber_builder().create().ok())
}

impl Connection {
    /// The envelope service, opened now if it was not there at [`connect`]: the daemon
    /// makes its status service first, and a client that connected in between had no
    /// envelope for as long as that daemon ran — a display kept drawing the previous
    /// daemon's. Call it while [`Connection::envelope`] is `None`; `true` once open.
    pub fn open_envelope_if_missing(
        &mut self,
        node: &Node<ipc::Service>,
        daemon: &DaemonSettings,
    ) -> bool {
        if self.envelope.is_none() {
            let en: Result<ServiceName, _> = daemon.envelope_service.as_str().try_into();
            if let Ok(en) = en {
                self.envelope = open_envelope(node, &en);
            }
        }
        self.envelope.is_some()
    }
}
