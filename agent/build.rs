//! The agent binary's code laid out for the steady state (docs/performance.md, "An agent's memory").
//!
//! `hot-symbols.txt` lists the functions a buoy runs tick after tick, hottest first, from `perf`
//! samples of a bench run (`tools/hot-symbols.sh` writes it again). The linker puts them first and
//! together: the kernel maps a process's code 64 KiB at a time around each page it touches, and
//! with the hot functions spread over the 10 MiB of code, nearly all of it was resident in every
//! agent. A function the list names that no longer exists is skipped; one it misses is laid out
//! as before. Only LLD reads the list: it is the Rust toolchain's linker for this target since
//! 1.90 (the workspace's minimum). `BST_AGENT_CODE_LAYOUT=default` leaves the layout to the
//! linker, for another linker.

fn main() {
    println!("cargo:rerun-if-changed=hot-symbols.txt");
    println!("cargo:rerun-if-env-changed=BST_AGENT_CODE_LAYOUT");
    let target = std::env::var("TARGET").unwrap_or_default();
    let wanted = std::env::var("BST_AGENT_CODE_LAYOUT").map_or(true, |v| v != "default");
    if target == "x86_64-unknown-linux-gnu" && wanted {
        let dir = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
        println!("cargo:rustc-link-arg-bin=agent=-Wl,--symbol-ordering-file={dir}/hot-symbols.txt");
        println!("cargo:rustc-link-arg-bin=agent=-Wl,--no-warn-symbol-ordering");
    }
}
