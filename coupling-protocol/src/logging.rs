//! iceoryx2's own log messages, through `tracing` and one short line each.
//!
//! iceoryx2 logs with the `Debug` dump of the object that logs as the message's origin: for a
//! node, a port or a service that is several kB of nested structures on one warning (its
//! console logger prints them whole). One such: a subscriber whose publisher went away with a
//! sample unread (`warn!(from self, ...)` in iceoryx2 0.10's `port/details/receiver.rs`, the
//! survivor of a killed peer), whose origin is the receiver with its connections and segments. Routed here, a message keeps the origin's type name only
//! (`Node`, `Publisher`), cut as an abort reason is, and goes to `tracing` at iceoryx2's level,
//! so that `RUST_LOG` selects it like the engines' own messages (to stderr in a program
//! without a tracing subscriber). Below `warn` nothing is even
//! formatted, unless `IOX2_LOG_LEVEL` asks for it.

use crate::messages::shown_reason;
use iceoryx2::prelude::{set_log_level_from_env_or, set_logger, LogLevel};
use std::sync::Once;

struct ToTracing;

impl iceoryx2_log::Log for ToTracing {
    fn log(&self, level: LogLevel, origin: core::fmt::Arguments, message: core::fmt::Arguments) {
        let line = one_line(&origin.to_string(), &message.to_string());
        // A program without a tracing subscriber (the runner, `exchange`) still shows what
        // iceoryx2's own console logger would have, one line each.
        if !tracing::dispatcher::has_been_set() {
            if level >= LogLevel::Warn {
                eprintln!("{line}");
            }
            return;
        }
        match level {
            LogLevel::Trace => tracing::trace!("{line}"),
            LogLevel::Debug => tracing::debug!("{line}"),
            LogLevel::Info => tracing::info!("{line}"),
            LogLevel::Warn => tracing::warn!("{line}"),
            LogLevel::Error | LogLevel::Fatal => tracing::error!("{line}"),
        }
    }
}

/// "iceoryx2: TYPE: MESSAGE", with the origin cut to what precedes its first `{`, `(` or
/// space (a `Debug` dump's type name, or a function name such as `Node::list`).
fn one_line(origin: &str, message: &str) -> String {
    let name = origin
        .split(['{', '(', ' ', '\n'])
        .next()
        .unwrap_or_default();
    let name: String = name.chars().take(80).collect();
    shown_reason(&format!("iceoryx2: {name}: {message}"))
}

/// Sends iceoryx2's messages to `tracing` (once per process; the first call wins). Called
/// before any iceoryx2 resource of a run is touched ([`crate::ports::run_config`]).
pub fn route_iceoryx2_logs() {
    static ROUTED: Once = Once::new();
    ROUTED.call_once(|| {
        static LOGGER: ToTracing = ToTracing;
        set_logger(&LOGGER);
        set_log_level_from_env_or(LogLevel::Warn);
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shape of an iceoryx2 warning as its console logger printed it: the origin is the
    /// `Debug` dump of a port, here 20 kB.
    #[test]
    fn a_warning_with_a_debug_dump_as_origin_is_one_short_line() {
        let dump = format!(
            "Publisher {{ port_id: UniquePublisherId(1), config: Config {{ {} }} }}",
            "segment: SharedMemory { name: \"x\", size: 4096, has_ownership: true }, ".repeat(300)
        );
        assert!(dump.len() > 20_000);
        let line = one_line(
            &dump,
            "Unable to deliver the sample: the subscriber is gone.",
        );
        assert_eq!(
            line,
            "iceoryx2: Publisher: Unable to deliver the sample: the subscriber is gone."
        );
        assert_eq!(one_line("Node::list()", "x"), "iceoryx2: Node::list: x");
        let long = one_line("Node", &"y\n".repeat(5000));
        assert_eq!(long.lines().count(), 1);
        assert!(long.chars().count() < 1050, "{}", long.len());
    }
}
