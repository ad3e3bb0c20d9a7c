//! Writing results to stdout. A closed pipe (`redmotion inspect ... | head`) ends the program
//! quietly instead of panicking as `println!` would.

use std::io::Write;

/// Writes `text` to stdout; a broken pipe exits with status 0.
pub fn print(text: &str) -> std::io::Result<()> {
    let mut stdout = std::io::stdout().lock();
    match stdout
        .write_all(text.as_bytes())
        .and_then(|()| stdout.flush())
    {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => std::process::exit(0),
        other => other,
    }
}
