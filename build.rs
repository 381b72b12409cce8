//! Links the `ptswarm` binary for a swarm of many processes on few CPUs, where a process
//! switch costs what the new process's first touch of each of its pages costs: a swarm of 64
//! followers on 2 CPUs switches between 66 processes tens of thousands of times a second, and
//! each process needs its own address translations for the pages it runs through.
//!
//! - `-z max-page-size=0x200000`: each segment's address agrees with its file offset modulo
//!   2 MiB (by default modulo 4 KiB only). The file does not grow; only the addresses move.
//!   The same objects linked both ways, the lock-step tree of 64 alternated in 5 pairs: 1 748-2 341
//!   ticks/s against 1 534-1 843, ahead in all 5; the paced one, 5 pairs: 1 039-1 083 CPU µs per
//!   tick against 1 231-1 277 (docs/performance-log.md, 2026-12-24, 15:30-15:55 UTC). The page
//!   cache holds much of the binary in large folios (16-128 KiB; `/proc/kpageflags`), and with
//!   the file offsets and the addresses aligned the processor can likely cover a folio's pages
//!   with fewer TLB entries; the mechanism is not measured (this VM has no TLB counters), the
//!   effect is.
//! - `--symbol-ordering-file build/hot-symbols.txt`: the functions a running swarm executes
//!   every tick (profiled by `scripts/hot_symbols.sh`) are placed next to each other at the
//!   start of the code, instead of wherever their crates' code lies in the 22 MiB binary. A
//!   follower of the paced tree of 64 touched 83 pages of the binary per tick before, 52
//!   after (`/proc/<pid>/clear_refs` and `smaps`); see docs/performance-log.md, "Hot code in
//!   one place" (2026-12-25), for what that bought. Only a linker that knows the option takes
//!   it (LLD, the default of Rust >= 1.90 on x86_64 Linux, and mold): a trivial program is
//!   linked with it first, and without it the build goes on with a warning. Names the
//!   linker does not find (the file is older than the code) are skipped.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-changed=build/hot-symbols.txt");
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    if os != "linux" {
        return;
    }
    println!("cargo::rustc-link-arg-bin=ptswarm=-Wl,-z,max-page-size=0x200000");
    let dir = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let order = dir.join("build").join("hot-symbols.txt");
    if !order.exists() {
        return;
    }
    let args = [
        format!("-Wl,--symbol-ordering-file={}", order.display()),
        "-Wl,--no-warn-symbol-ordering".to_string(),
    ];
    if links_with(&args) {
        for a in &args {
            println!("cargo::rustc-link-arg-bin=ptswarm={a}");
        }
    } else {
        println!(
            "cargo::warning=the linker takes no --symbol-ordering-file (LLD and mold do): \
             the swarm's hot code is not placed together, and a large swarm runs slower \
             (see build.rs)"
        );
    }
}

/// Whether a trivial program links with the link arguments `args`, with this build's rustc,
/// target, linker and flags.
fn links_with(args: &[String]) -> bool {
    let (Ok(rustc), Ok(out), Ok(target)) = (
        std::env::var("RUSTC"),
        std::env::var("OUT_DIR"),
        std::env::var("TARGET"),
    ) else {
        return false;
    };
    let out = Path::new(&out);
    let src = out.join("probe_link_args.rs");
    if std::fs::write(&src, "fn main() {}\n").is_err() {
        return false;
    }
    let mut cmd = Command::new(rustc);
    cmd.arg("--target")
        .arg(&target)
        .arg("--crate-type=bin")
        .arg("-o")
        .arg(out.join("probe_link_args"))
        .arg(&src);
    if let Ok(linker) = std::env::var("RUSTC_LINKER") {
        cmd.arg(format!("-Clinker={linker}"));
    }
    let flags = std::env::var("CARGO_ENCODED_RUSTFLAGS").unwrap_or_default();
    cmd.args(flags.split('\x1f').filter(|f| !f.is_empty()));
    cmd.args(args.iter().map(|a| format!("-Clink-arg={a}")));
    cmd.stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}
