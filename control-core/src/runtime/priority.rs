//! Real-time priority for the control thread.

/// Whether the control thread got real-time priority.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Priority {
    /// `SCHED_FIFO` granted.
    RealTime,
    /// Refused by the OS; the loop runs at normal priority.
    Normal(String),
}

/// Asks the OS for real-time (FIFO) priority for the calling thread.
#[must_use]
pub fn request_realtime_priority() -> Priority {
    use thread_priority::{
        RealtimeThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy, set_thread_priority_and_policy,
        thread_native_id,
    };
    let policy = ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo);
    let prio = ThreadPriority::Crossplatform(80_u8.try_into().unwrap_or_default());
    match set_thread_priority_and_policy(thread_native_id(), prio, policy) {
        Ok(()) => Priority::RealTime,
        // EPERM is the usual answer for a normal user: say what would grant it.
        Err(thread_priority::Error::OS(1)) => Priority::Normal(
            "the OS refused it (EPERM): it needs CAP_SYS_NICE or a real-time priority limit, e.g. `ulimit -r 99` \
             or an rtprio line in /etc/security/limits.conf"
                .to_owned(),
        ),
        Err(thread_priority::Error::OS(code)) => {
            Priority::Normal(format!("the OS refused it: {}", std::io::Error::from_raw_os_error(code)))
        }
        Err(e) => Priority::Normal(format!("{e:?}")),
    }
}
