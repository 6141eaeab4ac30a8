//! The `rover` executable is linked statically where `.cargo/rustc-wrapper` is meant to
//! do so (a GNU/Linux host with glibc's `libc.a`, no wrapper of the environment's own):
//! a dynamic `rover` starts ~0.6 ms slower, which outside programs timing whole
//! `rover solve` processes would see (issue 3), and nothing else would notice.

use std::process::Command;

/// `PT_INTERP`: the program header naming the dynamic loader.
const PT_INTERP: u32 = 3;

/// The program header types of a 64-bit little-endian ELF file.
fn program_header_types(elf: &[u8]) -> Vec<u32> {
    assert!(
        elf.len() >= 64 && &elf[..4] == b"\x7fELF",
        "not an ELF file"
    );
    assert_eq!((elf[4], elf[5]), (2, 1), "not 64-bit little-endian");
    let u16_at = |o: usize| u16::from_le_bytes([elf[o], elf[o + 1]]) as usize;
    let phoff = u64::from_le_bytes(elf[0x20..0x28].try_into().unwrap()) as usize;
    let (phentsize, phnum) = (u16_at(0x36), u16_at(0x38));
    (0..phnum)
        .map(|k| {
            let o = phoff + k * phentsize;
            u32::from_le_bytes(elf[o..o + 4].try_into().unwrap())
        })
        .collect()
}

fn static_libc_installed() -> bool {
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    Command::new(cc)
        .arg("-print-file-name=libc.a")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .is_some_and(|p| std::path::Path::new(p.trim()).is_file())
}

#[test]
fn rover_has_no_dynamic_loader_where_the_wrapper_links_it_statically() {
    let expected = cfg!(all(target_os = "linux", target_env = "gnu"))
        && std::env::var_os("RUSTC_WRAPPER").is_none()
        && static_libc_installed();
    if !expected {
        eprintln!("not expected to be static here: skipped");
        return;
    }
    let elf = std::fs::read(env!("CARGO_BIN_EXE_rover")).expect("reading the rover executable");
    let types = program_header_types(&elf);
    assert!(!types.is_empty(), "no program headers");
    assert!(
        !types.contains(&PT_INTERP),
        "rover names a dynamic loader: .cargo/rustc-wrapper did not link it statically"
    );
}

#[test]
fn a_dynamic_executable_is_told_apart() {
    // This test binary itself is linked the default way (the wrapper changes only
    // `rover`): on GNU/Linux it names the dynamic loader, which shows the check above
    // can fail.
    if !cfg!(all(target_os = "linux", target_env = "gnu")) || cfg!(target_feature = "crt-static") {
        return;
    }
    let me = std::fs::read(std::env::current_exe().unwrap()).unwrap();
    assert!(program_header_types(&me).contains(&PT_INTERP));
}
