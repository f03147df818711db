//! Standard output and standard error that behave in pipes. `thaw check scene.toml | head
//! -3` closes thaw's standard output early; the next write then fails with a broken pipe
//! (Rust ignores SIGPIPE), and `println!` would panic with a backtrace. Here a broken pipe
//! on either stream ends thaw quietly with exit code 0, as command-line tools do when their
//! reader has seen enough.
//!
//! `main.rs` declares this module first, with `#[macro_use]`, so the `println!`, `print!`
//! and `eprintln!` below replace the standard library's in the whole crate: every line
//! thaw prints, now or later, goes through [`stdout`] or [`stderr`].

use std::fmt::Arguments;
use std::io::{self, Write};

/// Exit code when standard output or standard error was closed by its reader.
const EXIT_PIPE_CLOSED: i32 = 0;
/// Exit code when standard output cannot be written for another reason (a full disk).
const EXIT_OUTPUT_FAILED: i32 = 1;

/// `println!` that ends thaw quietly when standard output is closed.
macro_rules! println {
    () => {
        $crate::pipe::stdout(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::pipe::stdout(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` that ends thaw quietly when standard output is closed.
macro_rules! print {
    ($($arg:tt)*) => {
        $crate::pipe::stdout(format_args!($($arg)*))
    };
}

/// `eprintln!` that ends thaw quietly when standard error is closed.
macro_rules! eprintln {
    () => {
        $crate::pipe::stderr(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::pipe::stderr(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// Write to standard output. A closed pipe exits 0; any other failure (a full disk) is
/// reported on standard error and exits 1, since what thaw prints there is the result.
pub fn stdout(args: Arguments<'_>) {
    let mut out = io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.flush()) {
        if is_closed(&e) {
            std::process::exit(EXIT_PIPE_CLOSED);
        }
        let _ = writeln!(io::stderr(), "error: cannot write to standard output: {e}");
        std::process::exit(EXIT_OUTPUT_FAILED);
    }
}

/// Write to standard error. A closed pipe exits 0; other failures lose the message, and the
/// command goes on (its results are files, or standard output).
pub fn stderr(args: Arguments<'_>) {
    if let Err(e) = io::stderr().lock().write_fmt(args) {
        exit_if_closed(&e);
    }
}

/// Write to standard error and ignore every failure: for the last message of a failed
/// command, whose exit code must say that it failed even when no one reads the message.
pub fn stderr_last(args: Arguments<'_>) {
    let _ = io::stderr().lock().write_fmt(args);
}

/// Standard error for the log (`tracing`): a closed pipe ends thaw quietly there too (the
/// log would otherwise report the failure with `eprintln!`, which panics).
pub struct LogWriter;

impl Write for LogWriter {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        io::stderr().write(buf).inspect_err(exit_if_closed)
    }

    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        io::stderr().write_all(buf).inspect_err(exit_if_closed)
    }

    fn flush(&mut self) -> io::Result<()> {
        io::stderr().flush().inspect_err(exit_if_closed)
    }
}

fn is_closed(e: &io::Error) -> bool {
    e.kind() == io::ErrorKind::BrokenPipe
}

fn exit_if_closed(e: &io::Error) {
    if is_closed(e) {
        std::process::exit(EXIT_PIPE_CLOSED);
    }
}
