//! Every CRC a written file carries is right, for the iteration log and the
//! animation with every compression: each attachment's and the summary's
//! are computed and match; the data section's (every byte before
//! `DataEnd`) and each chunk's (its uncompressed records) are not computed
//! (0, as MCAP allows), or, if they are, match. The file is walked record
//! by record from its raw bytes and each CRC recomputed here, independently
//! of the `mcap` crate; a chunk's own CRC is checked where its records are
//! stored uncompressed (the Python test checks every file with the official
//! reader's `validate_crcs=True`).

use std::path::Path;

use crate::common;
use sbcd_mcap::{AnimationWriter, LogCompression, LogOptions, McapObserver};
use sbcd_solver::{Observer, Rollout};

/// CRC-32 (IEEE, reflected, the one MCAP uses), table-driven.
fn crc32(bytes: &[u8]) -> u32 {
    let table: Vec<u32> = (0..256u32)
        .map(|n| {
            (0..8).fold(n, |c, _| {
                if c & 1 == 1 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                }
            })
        })
        .collect();
    !bytes.iter().fold(!0u32, |c, &b| {
        table[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8)
    })
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

/// Offset just past a length-prefixed string or byte array (`u32` or `u64` length).
fn skip_prefixed(b: &[u8], at: usize, wide: bool) -> usize {
    if wide {
        at + 8 + u64_at(b, at) as usize
    } else {
        at + 4 + u32_at(b, at) as usize
    }
}

const MAGIC: &[u8] = b"\x89MCAP0\r\n";
const CHUNK: u8 = 0x06;
const ATTACHMENT: u8 = 0x09;
const DATA_END: u8 = 0x0F;
const FOOTER: u8 = 0x02;

/// What a file had: its chunks, its attachments (each CRC checked), a
/// `DataEnd` record and a summary (its CRC checked).
#[derive(Debug, Default)]
struct Checked {
    chunks: usize,
    attachments: usize,
    data_section: bool,
    summary: bool,
}

/// Walks the file's records and checks every CRC; panics naming the first wrong one.
fn check_crcs(path: &Path) -> Checked {
    let b = common::read_file(path);
    assert_eq!(&b[..8], MAGIC, "{}: no MCAP magic", path.display());
    let mut checked = Checked::default();
    let mut at = 8;
    let mut summary_start = None;
    while at + 9 <= b.len() {
        let (op, len) = (b[at], u64_at(&b, at + 1) as usize);
        let body = at + 9;
        assert!(
            body + len <= b.len(),
            "{}: record at {at} cut short",
            path.display()
        );
        match op {
            CHUNK => {
                let compression_at = body + 28;
                let compression_end = skip_prefixed(&b, compression_at, false);
                let compression = &b[compression_at + 4..compression_end];
                let records_len = u64_at(&b, compression_end) as usize;
                let records = &b[compression_end + 8..compression_end + 8 + records_len];
                let crc = u32_at(&b, body + 24);
                if crc != 0 && compression.is_empty() {
                    assert_eq!(crc, crc32(records), "{}: chunk at {at}", path.display());
                }
                checked.chunks += 1;
            }
            ATTACHMENT => {
                let data_end = skip_prefixed(
                    &b,
                    skip_prefixed(&b, skip_prefixed(&b, body + 16, false), false),
                    true,
                );
                let crc = u32_at(&b, data_end);
                assert_ne!(crc, 0, "{}: attachment at {at} has no CRC", path.display());
                assert_eq!(
                    crc,
                    crc32(&b[body..data_end]),
                    "{}: attachment",
                    path.display()
                );
                checked.attachments += 1;
            }
            DATA_END => {
                let crc = u32_at(&b, body);
                if crc != 0 {
                    assert_eq!(crc, crc32(&b[..at]), "{}: data-section CRC", path.display());
                }
                checked.data_section = true;
                summary_start = Some(body + len);
            }
            FOOTER => {
                let start = u64_at(&b, body) as usize;
                let crc = u32_at(&b, body + 16);
                if start != 0 {
                    assert_eq!(
                        Some(start),
                        summary_start,
                        "{}: summary start",
                        path.display()
                    );
                    assert_ne!(crc, 0, "{}: no summary CRC", path.display());
                    assert_eq!(
                        crc,
                        crc32(&b[start..body + 16]),
                        "{}: summary CRC",
                        path.display()
                    );
                    checked.summary = true;
                }
            }
            _ => {}
        }
        at = body + len;
    }
    assert_eq!(&b[at..], MAGIC, "{}: no closing magic", path.display());
    checked
}

const N: usize = 12;

fn log_and_animation(dir: &Path, compression: LogCompression) -> [std::path::PathBuf; 2] {
    let options = LogOptions {
        compression,
        ..LogOptions::default()
    };
    let log = dir.join(format!("{compression:?}.mcap"));
    let mut observer =
        McapObserver::create_with_options(&log, false, common::scene(N), &common::info(), options)
            .unwrap();
    let (states, inputs) = common::rollout(N, 0.5, 0.01, 0);
    for i in 0..4 {
        let (states, inputs) = common::rollout(N, 0.5, 0.01, i);
        observer.observe(
            &common::iteration_info(i as usize),
            Rollout {
                states: &states,
                inputs: &inputs,
            },
        );
    }
    observer.finish().unwrap();
    let animation = dir.join(format!("{compression:?}-animation.mcap"));
    AnimationWriter::create_with_options(
        &animation,
        false,
        common::scene(N),
        &common::info(),
        options,
    )
    .unwrap()
    .write_plan(Rollout {
        states: &states,
        inputs: &inputs,
    })
    .unwrap();
    [log, animation]
}

#[test]
fn every_crc_of_every_file_is_right() {
    let dir = common::scratch_dir("crcs");
    for compression in [
        LogCompression::None,
        LogCompression::Lz4,
        LogCompression::Zstd,
    ] {
        for path in log_and_animation(&dir, compression) {
            let checked = check_crcs(&path);
            assert!(checked.chunks >= 1, "{}: {checked:?}", path.display());
            assert_eq!(checked.attachments, 2, "{}: {checked:?}", path.display());
            assert!(
                checked.data_section && checked.summary,
                "{}: {checked:?}",
                path.display()
            );
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_crc_is_the_standard_one() {
    // The check value of CRC-32/ISO-HDLC.
    assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
}
