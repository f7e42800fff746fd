//! iceoryx2 and process helpers for the tests that run rollwatchd: an isolated node, a
//! status subscriber that waits for the daemon, the shared-memory files of a prefix, and
//! a daemon handle that never outlives a failing test.

use std::process::{Child, Output};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

pub type StatusSubscriber =
    iceoryx2::port::subscriber::Subscriber<ipc::Service, rollwatch_ipc::services::StatusSample, ()>;

/// A node on its own prefix (tests never share iceoryx2 resources), without iceoryx2's
/// signal handling (the test harness owns the signals).
pub fn node(prefix: &str) -> Node<ipc::Service> {
    node_at(prefix, None)
}

/// As [`node`], with iceoryx2's root path at `root` (a daemon that runs as another user
/// gets a root path of its own).
pub fn node_at(prefix: &str, root: Option<&std::path::Path>) -> Node<ipc::Service> {
    // The configuration rollwatch's own programs make: the same root path as the daemon's.
    let settings = rollwatch_core::daemon_settings::DaemonSettings {
        iceoryx2_prefix: Some(prefix.to_string()),
        iceoryx2_root_path: root.map(|r| format!("{}/", r.display())),
        ..Default::default()
    };
    let c = rollwatch_ipc::services::iceoryx2_config(&settings).unwrap();
    NodeBuilder::new()
        .config(&c)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap()
}

/// A subscriber of `rollwatch/status` (buffer 16), once the daemon has created it
/// (waits up to 30 s: the vcan VM is emulated).
pub fn status_subscriber(node: &Node<ipc::Service>) -> StatusSubscriber {
    subscriber_within(node, None, Duration::from_secs(30))
}

/// As [`status_subscriber`], for a daemon this test started: its exit (a configuration
/// it refused, a crash) is said at once with its status rather than waited out.
pub fn status_subscriber_of(node: &Node<ipc::Service>, daemon: &mut Daemon) -> StatusSubscriber {
    subscriber_within(node, Some(daemon), Duration::from_secs(60))
}

fn subscriber_within(
    node: &Node<ipc::Service>,
    mut daemon: Option<&mut Daemon>,
    limit: Duration,
) -> StatusSubscriber {
    let name: ServiceName = "rollwatch/status".try_into().unwrap();
    let end = Instant::now() + limit;
    loop {
        if let Ok(s) = node
            .service_builder(&name)
            .publish_subscribe::<rollwatch_ipc::services::StatusSample>()
            .open()
        {
            return s.subscriber_builder().buffer_size(16).create().unwrap();
        }
        if let Some(d) = daemon.as_mut() {
            if let Some(st) = d.child().try_wait().unwrap() {
                panic!("rollwatchd exited ({st}) before its status service appeared");
            }
        }
        assert!(
            Instant::now() < end,
            "the daemon's status service did not appear within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Paths of every iceoryx2 file of `prefix` in /dev/shm and the default root path (one
/// level of service/node folders included).
pub fn shm_files(prefix: &str) -> Vec<String> {
    let mut out = vec![];
    let root = rollwatch_ipc::root_path::default_root_path();
    for dir in ["/dev/shm", root.trim_end_matches('/')] {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let n = e.file_name().to_string_lossy().to_string();
            if n.contains(prefix) {
                out.push(format!("{dir}/{n}"));
            }
            if e.path().is_dir() {
                for f in std::fs::read_dir(e.path()).into_iter().flatten().flatten() {
                    if f.file_name().to_string_lossy().contains(prefix) {
                        out.push(f.path().display().to_string());
                    }
                }
            }
        }
    }
    out
}

/// What a daemon leaves behind: every file of `prefix` but the global management segment
/// iceoryx2 keeps per prefix on purpose.
pub fn shm_left(prefix: &str) -> Vec<String> {
    shm_files(prefix)
        .into_iter()
        .filter(|f| !f.ends_with(".global_mgmt"))
        .collect()
}

/// Tests use their own prefixes; leave no file of them in /dev/shm.
pub fn remove_shm(prefix: &str) {
    for f in shm_files(prefix) {
        let _ = std::fs::remove_file(f);
    }
}

/// A running rollwatchd that is killed (SIGKILL) if the test panics before stopping it,
/// so a failed test leaves no daemon behind.
pub struct Daemon(Option<Child>);

impl Daemon {
    pub fn new(child: Child) -> Daemon {
        Daemon(Some(child))
    }

    pub fn id(&self) -> u32 {
        self.0.as_ref().map_or(0, Child::id)
    }

    pub fn child(&mut self) -> &mut Child {
        self.0.as_mut().expect("daemon already stopped")
    }

    /// SIGTERM, then its exit (within 10 s) and its output.
    pub fn stop(mut self) -> Output {
        let mut child = self.0.take().expect("daemon already stopped");
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let end = Instant::now() + Duration::from_secs(10);
        while child.try_wait().unwrap().is_none() {
            if Instant::now() >= end {
                let _ = child.kill();
                panic!("rollwatchd did not stop on SIGTERM");
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        child.wait_with_output().unwrap()
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A client in this test process believes only the rollwatchd installed beside it
/// (`rollwatch_ipc::process`): the test binary lives in target/…/deps/, the daemon one
/// level up, so a link to it is put beside the test binary (judged by the daemon's
/// inode, as an install's would be).
pub fn rollwatchd_beside_this_test() {
    let me = std::env::current_exe().unwrap();
    let beside = me.parent().unwrap().join("rollwatchd");
    if std::fs::symlink_metadata(&beside).is_err() {
        let _ = std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_rollwatchd"), &beside);
    }
}
