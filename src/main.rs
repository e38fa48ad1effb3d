//! The `lls` binary: installs the signal handlers and runs the command line (`cli`), whose exit
//! code it returns (`ARCHITECTURE.md`).

mod cli;

/// Freed blocks of a megabyte and more are kept for the next big allocations instead of being
/// handed back to the OS (`lls::retain`, cargo feature `retain`: fresh pages are dear on the
/// machines measured; peak RSS 2.16 → 2.24 GB, `docs/scale.md`).
#[cfg(feature = "retain")]
#[global_allocator]
static ALLOCATOR: lls::retain::Retaining = lls::retain::Retaining;

fn main() {
    // SIGINT, SIGTERM and SIGHUP: long loops stop and discard their temporary outputs; a second
    // signal ends the process at once (a later run sweeps what it left, `lls::atomic`).
    let _ = ctrlc::set_handler(|| {
        if lls::interrupted() {
            std::process::exit(130);
        }
        lls::request_interrupt();
    });
    std::process::exit(cli::main());
}
