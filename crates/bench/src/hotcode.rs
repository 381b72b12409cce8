//! Where the swarm's hot functions lie in the running binary.
//!
//! `build.rs` links the `ptswarm` binary with the functions of `build/hot-symbols.txt` (the
//! ones a running swarm executes every tick, profiled by `scripts/hot_symbols.sh`) next to
//! each other: a process then touches fewer code pages per tick, which is what a switch between
//! many processes costs. The names carry a hash of their crate's build, so the file goes stale
//! when the code, a dependency or the toolchain changes, and the linker silently skips the
//! names it does not find. The benchmark reports how many it found, and how many 4 KiB pages
//! they span, so that a stale file shows.

use std::collections::{BTreeSet, HashSet};

use object::{Object, ObjectSymbol};
use serde::Serialize;

/// The functions of `build/hot-symbols.txt`, one mangled name a line, hottest first.
const LISTED: &str = include_str!("../../../build/hot-symbols.txt");

/// The hot functions' layout in a binary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct HotCode {
    /// Functions listed in `build/hot-symbols.txt`.
    pub listed: usize,
    /// Of those, found in the binary's symbol table.
    pub found: usize,
    /// Bytes of the functions found.
    pub bytes: u64,
    /// 4 KiB pages the functions found span.
    pub pages: usize,
}

impl HotCode {
    /// One line for the report: `421 of 421 listed hot functions (431 KiB) in 110 pages`, and
    /// a hint when fewer than half were found.
    pub fn describe(&self) -> String {
        let mut s = format!(
            "{} of {} listed hot functions ({} KiB) in {} pages of 4 KiB",
            self.found,
            self.listed,
            self.bytes.div_ceil(1024),
            self.pages
        );
        if self.found * 2 < self.listed {
            s.push_str(" (build/hot-symbols.txt is stale: run scripts/hot_symbols.sh)");
        }
        s
    }
}

/// The layout of the hot functions in the running executable (`/proc/self/exe`); `None` if
/// it cannot be read or parsed.
pub fn of_this_binary() -> Option<HotCode> {
    let data = std::fs::read("/proc/self/exe").ok()?;
    of_elf(&data, LISTED)
}

/// The layout in the ELF file `data` of the functions `listed` (one name a line).
pub fn of_elf(data: &[u8], listed: &str) -> Option<HotCode> {
    let file = object::File::parse(data).ok()?;
    let names: HashSet<&str> = listed.lines().filter(|l| !l.trim().is_empty()).collect();
    let found = file.symbols().filter_map(|s| {
        let name = s.name().ok()?;
        names
            .contains(name)
            .then(|| (name.to_string(), s.address(), s.size()))
    });
    Some(summarise(names.len(), found))
}

/// Counts the distinct names of `found` (`(name, address, size)`), their bytes and the pages
/// they span.
fn summarise(listed: usize, found: impl Iterator<Item = (String, u64, u64)>) -> HotCode {
    const PAGE: u64 = 4096;
    let mut names = BTreeSet::new();
    let mut pages = BTreeSet::new();
    let mut bytes = 0;
    for (name, address, size) in found {
        if !names.insert(name) {
            continue;
        }
        bytes += size;
        let last = address + size.max(1) - 1;
        pages.extend(address / PAGE..=last / PAGE);
    }
    HotCode {
        listed,
        found: names.len(),
        bytes,
        pages: pages.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summarise_counts_distinct_names_bytes_and_pages_works() {
        let found = [
            ("a".to_string(), 0x1000, 0x800),
            // Across a page boundary: two pages.
            ("b".to_string(), 0x1f00, 0x200),
            // The same name twice (a local symbol of two objects): counted once.
            ("b".to_string(), 0x1f00, 0x200),
            ("c".to_string(), 0x9000, 0x10),
        ];
        let h = summarise(5, found.into_iter());
        assert_eq!(
            h,
            HotCode {
                listed: 5,
                found: 3,
                bytes: 0xa10,
                pages: 3
            }
        );
        assert!(
            h.describe().starts_with("3 of 5 listed"),
            "{}",
            h.describe()
        );
        assert!(!h.describe().contains("stale"));
        let stale = summarise(7, [("a".to_string(), 0, 1)].into_iter());
        assert!(stale.describe().contains("stale"), "{}", stale.describe());
    }

    #[test]
    fn of_elf_finds_listed_functions_of_a_real_binary_works() {
        // This test's own executable: list two of its function symbols and a name it lacks.
        let data = std::fs::read("/proc/self/exe").unwrap();
        let file = object::File::parse(&*data).unwrap();
        let mut functions = file
            .symbols()
            .filter(|s| s.kind() == object::SymbolKind::Text && s.size() > 0)
            .filter_map(|s| Some((s.name().ok()?.to_string(), s.address(), s.size())));
        let a = functions.next().unwrap();
        let b = functions.find(|f| f.0 != a.0).unwrap();
        let listed = format!("{}\n{}\nno_such_function_anywhere\n", a.0, b.0);
        let h = of_elf(&data, &listed).unwrap();
        assert_eq!((h.listed, h.found), (3, 2), "{h:?}");
        assert!(h.bytes >= a.2 + b.2 && h.pages >= 1, "{h:?}");
        assert_eq!(of_elf(b"not an ELF file", &listed), None);
    }
}
