//! The `dfac` commands: their arguments and what they do. The binary parses the command line,
//! dispatches here and maps the [`Failure`](crate::exit::Failure) a command returns to the
//! process's exit status; the PIL parent's supervision of its children is
//! [`crate::pil::supervisor`].

pub mod args;
pub mod controller;
pub mod period;
pub mod pil;
pub mod run;
pub mod tools;

/// A line on stdout; a full disk or a closed pipe is an error (exit 3), not a panic.
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($t)*).map_err(|e| {
            $crate::exit::Failure::runtime(anyhow::Error::new(e).context("writing to stdout"))
        })?
    }};
}

/// Text on stdout without a newline, as [`say`].
macro_rules! say_raw {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        write!(std::io::stdout().lock(), $($t)*).map_err(|e| {
            $crate::exit::Failure::runtime(anyhow::Error::new(e).context("writing to stdout"))
        })?
    }};
}

pub(crate) use {say, say_raw};
