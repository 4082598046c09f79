//! Guards: `sbcd recover` refuses what is not an MCAP file (empty, JSON,
//! random bytes, a device, a FIFO) with exit 2 and writes nothing; it never
//! writes through a fixed temporary name, so neither its input (even one
//! named `OUT.mcap.partial`) nor an unrelated file next to the output is
//! touched; an output that is the input is refused.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::{data, run};

fn scratch(name: &str) -> PathBuf {
    let path = crate::common::scratch("recover", name);
    let _ = std::fs::remove_file(&path);
    path
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A short, complete iteration log of the still task at `path`.
fn log(path: &Path) {
    let done = Command::new(env!("CARGO_BIN_EXE_sbcd"))
        .args([
            "solve",
            data("tasks/still.json").to_str().unwrap(),
            "--mcap",
            s(path),
            "--force",
        ])
        .output()
        .unwrap();
    assert_eq!(done.status.code(), Some(0));
}

fn refused(args: &[&str], needle: &str) {
    let done = run(args);
    let stderr = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(stderr.contains(needle), "{args:?}: {stderr}");
}

#[test]
fn what_is_not_an_mcap_file_is_refused_and_nothing_is_written() {
    let empty = scratch("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let random = scratch("random.mcap");
    std::fs::write(
        &random,
        (0..4096u32)
            .map(|i| (i * 7919 % 251) as u8)
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let json = data("tasks/still.json");
    for (input, needle) in [
        (empty.as_path(), "not an MCAP file"),
        (random.as_path(), "not an MCAP file"),
        (json.as_path(), "not an MCAP file"),
        (Path::new("/dev/zero"), "regular file"),
    ] {
        let out = scratch("refused.mcap");
        refused(&["recover", s(input), "--out", s(&out)], needle);
        assert!(!out.exists(), "{input:?}: an output was written");
    }
    let fifo = scratch("fifo.mcap");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    refused(&["recover", s(&fifo)], "FIFO");
}

#[test]
fn the_input_and_its_neighbours_are_never_written() {
    // The input is named as the old fixed temporary name of the output.
    let input = scratch("run.mcap.partial");
    log(&input);
    let before = std::fs::read(&input).unwrap();
    let out = scratch("run.mcap");
    let done = run(&["recover", s(&input), "--out", s(&out)]);
    assert_eq!(done.status.code(), Some(0));
    assert_eq!(std::fs::read(&input).unwrap(), before, "the input changed");
    assert!(
        mcap::Summary::read(&std::fs::read(&out).unwrap())
            .unwrap()
            .is_some()
    );
    // An unrelated `b.mcap.partial` next to the output is left alone.
    let neighbour = scratch("b.mcap.partial");
    std::fs::write(&neighbour, "keep").unwrap();
    let b = scratch("b.mcap");
    let done = run(&["recover", s(&input), "--out", s(&b)]);
    assert_eq!(done.status.code(), Some(0));
    assert_eq!(std::fs::read_to_string(&neighbour).unwrap(), "keep");
    // The output is the input: refused whatever --force says.
    refused(
        &["recover", s(&input), "--out", s(&input), "--force"],
        "is the input",
    );
    assert_eq!(std::fs::read(&input).unwrap(), before);
    // No temporary file is left in the folder.
    let folder = input.parent().unwrap();
    let left: Vec<_> = std::fs::read_dir(folder)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".sbcd-partial"))
        .collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");
}
