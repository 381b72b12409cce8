//! Links the `ptswarm` binary with `-z max-page-size=0x200000`: each segment's address then
//! agrees with its file offset modulo 2 MiB (by default modulo 4 KiB only). The file does not
//! grow; only the addresses move.
//!
//! Why: a swarm of 64 followers on 2 CPUs switches between 66 processes tens of thousands of
//! times a second, and each process needs its own address translations for the code it runs.
//! The same objects linked both ways, the lock-step tree of 64 alternated in 5 pairs: 1 748-2 341
//! ticks/s against 1 534-1 843, ahead in all 5; the paced one, 5 pairs: 1 039-1 083 CPU µs per
//! tick against 1 231-1 277 (docs/performance-log.md, 2026-12-24, 15:30-15:55 UTC). The page
//! cache holds much of the binary in large folios (16-128 KiB; `/proc/kpageflags`), and with
//! the file offsets and the addresses aligned the processor can likely cover a folio's pages
//! with fewer TLB entries; the mechanism is not measured (this VM has no TLB counters), the
//! effect is.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    if os == "linux" {
        println!("cargo::rustc-link-arg-bin=ptswarm=-Wl,-z,max-page-size=0x200000");
    }
}
