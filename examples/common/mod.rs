//! The examples' command line: `--name value` pairs looked up by name, and flags. A value that
//! does not parse stops the example with a message naming it (never the default in its place).

#![allow(dead_code, reason = "each example uses some of these")]

use std::str::FromStr;

/// The value after `name`, if `name` is given.
pub(crate) fn value(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

/// The value after `name` parsed, or `default` where `name` is not given; a value that does
/// not parse (or is missing) exits with status 2 and a message.
pub(crate) fn num<T: FromStr>(name: &str, default: T) -> T {
    let given = std::env::args().any(|a| a == name);
    match value(name) {
        Some(v) => v.parse().unwrap_or_else(|_| {
            eprintln!("{name} {v:?}: not a valid value");
            std::process::exit(2)
        }),
        None if given => {
            eprintln!("{name}: a value must follow it");
            std::process::exit(2)
        }
        None => default,
    }
}

/// Whether `name` is given.
pub(crate) fn flag(name: &str) -> bool {
    std::env::args().any(|a| a == name)
}
