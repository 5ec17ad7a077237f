//! What the tools show on stderr while engines run: log lines, and on a terminal one status
//! line kept below them; the time-left format both the runner (`cfddem-run`) and the
//! scheduler ([`crate::schedule`]) print.

use std::io::Write;
use std::sync::Mutex;

/// A tool's stderr: log lines, and on a terminal one status line kept below them (cleared
/// before each log line and drawn again after it). Written by hand rather than with a
/// progress-bar crate: it is one line of text, and the log lines of several threads must
/// interleave with it, which a mutex around stderr does directly.
pub struct Display {
    tty: bool,
    status: Mutex<String>,
}

impl Display {
    /// `tty`: stderr is a terminal (status line redrawn in place); otherwise only log lines.
    pub fn new(tty: bool) -> Self {
        Self {
            tty,
            status: Mutex::new(String::new()),
        }
    }

    /// Whether the status line is drawn (stderr is a terminal).
    pub fn is_terminal(&self) -> bool {
        self.tty
    }

    /// Writes one log line (above the status line on a terminal).
    pub fn log(&self, line: &str) {
        let status = self.status.lock().unwrap_or_else(|e| e.into_inner());
        let mut err = std::io::stderr().lock();
        if self.tty && !status.is_empty() {
            let _ = write!(err, "\r\x1b[2K{line}\n{status}");
        } else {
            let _ = writeln!(err, "{line}");
        }
        let _ = err.flush();
    }

    /// Replaces the status line, cut to the terminal's width (terminal only: off a terminal
    /// it does nothing, so that a log never holds redraws).
    pub fn set_status(&self, text: String) {
        if !self.tty {
            return;
        }
        let mut status = self.status.lock().unwrap_or_else(|e| e.into_inner());
        let mut err = std::io::stderr().lock();
        let text: String = text
            .chars()
            .take(terminal_width().saturating_sub(1))
            .collect();
        let _ = write!(err, "\r\x1b[2K{text}");
        let _ = err.flush();
        *status = text;
    }

    /// Removes the status line (before the tool's last lines).
    pub fn clear(&self) {
        let mut status = self.status.lock().unwrap_or_else(|e| e.into_inner());
        if self.tty && !status.is_empty() {
            let _ = write!(std::io::stderr(), "\r\x1b[2K");
            status.clear();
        }
    }
}

/// Columns of the terminal on stderr (80 when it cannot be asked).
pub fn terminal_width() -> usize {
    // SAFETY: TIOCGWINSZ fills a winsize struct we own.
    let mut size: libc::winsize = unsafe { std::mem::zeroed() };
    let ok = unsafe { libc::ioctl(libc::STDERR_FILENO, libc::TIOCGWINSZ, &mut size) } == 0;
    if ok && size.ws_col > 0 {
        size.ws_col as usize
    } else {
        80
    }
}

/// 75 -> "1m15s", 4000 -> "1h06m".
pub fn format_duration(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s}s"),
        60..3600 => format!("{}m{:02}s", s / 60, s % 60),
        _ => format!("{}h{:02}m", s / 3600, (s % 3600) / 60),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_left_reads_in_seconds_minutes_or_hours() {
        assert_eq!(format_duration(7.4), "7s");
        assert_eq!(format_duration(75.0), "1m15s");
        assert_eq!(format_duration(4000.0), "1h06m");
        assert_eq!(format_duration(-3.0), "0s");
    }
}
