//! `[realtime]`: SCHED_FIFO, CPU affinity, mlockall, each warned about or refused.

/// Applies `[realtime]`: SCHED_FIFO, CPU affinity, mlockall. Each that fails is a
/// warning, or an error when `required`.
pub fn apply_realtime(rt: &rollwatch_io::config::RealtimeSettings) -> Result<(), String> {
    let mut problems = Vec::new();
    if let Some(cpu) = rt.cpu {
        // SAFETY: plain libc calls on a zeroed cpu_set_t owned here.
        let ok = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
        };
        if !ok {
            problems.push(format!(
                "CPU affinity {cpu}: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    if rt.priority > 0 {
        let param = libc::sched_param {
            sched_priority: i32::from(rt.priority),
        };
        // SAFETY: valid param for the calling thread.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
            problems.push(format!(
                "SCHED_FIFO priority {}: {} (needs CAP_SYS_NICE or LimitRTPRIO)",
                rt.priority,
                std::io::Error::last_os_error()
            ));
        }
    }
    if rt.mlockall {
        // SAFETY: no pointers involved.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            problems.push(format!(
                "mlockall: {} (needs CAP_IPC_LOCK or LimitMEMLOCK=infinity)",
                std::io::Error::last_os_error()
            ));
        }
    }
    if problems.is_empty() {
        if rt.priority > 0 || rt.cpu.is_some() || rt.mlockall {
            tracing::info!(priority = rt.priority, cpu = ?rt.cpu, mlockall = rt.mlockall, "real-time settings applied");
        }
        return Ok(());
    }
    let text = problems.join("; ");
    if rt.required {
        Err(format!("[realtime] required but not permitted: {text}"))
    } else {
        tracing::warn!("[realtime] not applied: {text}");
        Ok(())
    }
}
