//! The `metaray` binary: everything is in the library's [`metaray_cli::run`].

use std::process::ExitCode;

fn main() -> ExitCode {
    // Mesa's Vulkan device-select layer probes for a Wayland display and prints an error line
    // where there is none (servers, CI); it only reorders adapters, which metaray ranks itself.
    // Set before any thread starts.
    if std::env::var_os("NODEVICE_SELECT").is_none() {
        std::env::set_var("NODEVICE_SELECT", "1");
    }
    ExitCode::from(metaray_cli::run(std::env::args_os()))
}
