//! Unusable output paths give a typed error before anything is solved: a
//! missing folder, a folder that is a file, a directory as the output, an
//! existing file without `force` (which `force` then overwrites), and an
//! invalid scene (a contact on a missing surface, a normal that is not a
//! unit vector); the checks leave nothing behind.

use crate::common;
use sbcd_mcap::{AnimationWriter, McapLogError, McapObserver, check_output_path};

#[test]
fn bad_paths_give_typed_errors() {
    let dir = common::scratch_dir("bad-paths");
    let scene = common::scene(4);
    let info = common::info();

    let missing = dir.join("no-such-folder").join("log.mcap");
    assert!(matches!(
        check_output_path(&missing, false),
        Err(McapLogError::FolderMissing { .. })
    ));
    assert!(matches!(
        McapObserver::create(&missing, true, scene.clone(), &info),
        Err(McapLogError::FolderMissing { .. })
    ));

    let file = dir.join("plain-file");
    std::fs::write(&file, b"x").unwrap();
    let under_file = file.join("log.mcap");
    assert!(matches!(
        check_output_path(&under_file, false),
        Err(McapLogError::FolderMissing { .. })
    ));
    assert!(matches!(
        AnimationWriter::create(&under_file, false, scene.clone(), &info),
        Err(McapLogError::FolderMissing { .. })
    ));

    assert!(matches!(
        check_output_path(&dir, true),
        Err(McapLogError::IsADirectory { .. })
    ));
    assert!(matches!(
        McapObserver::create(&dir, true, scene.clone(), &info),
        Err(McapLogError::IsADirectory { .. })
    ));

    let existing = dir.join("existing.mcap");
    std::fs::write(&existing, b"old").unwrap();
    let err = McapObserver::create(&existing, false, scene.clone(), &info).unwrap_err();
    assert!(matches!(err, McapLogError::FileExists { .. }));
    assert!(err.to_string().contains("existing.mcap") && err.to_string().contains("--force"));
    assert!(matches!(
        check_output_path(&existing, false),
        Err(McapLogError::FileExists { .. })
    ));
    assert_eq!(
        std::fs::read(&existing).unwrap(),
        b"old",
        "a failed create must not touch the file"
    );
    check_output_path(&existing, true).unwrap();
    McapObserver::create(&existing, true, scene.clone(), &info)
        .unwrap()
        .finish()
        .unwrap();
    assert!(std::fs::read(&existing).unwrap().starts_with(mcap::MAGIC));

    // A fresh path passes the check and the check leaves no file behind.
    let fresh = dir.join("fresh.mcap");
    check_output_path(&fresh, false).unwrap();
    assert!(!fresh.exists());

    // A read-only file system refuses even root.
    if std::path::Path::new("/proc/self").is_dir() {
        assert!(check_output_path(std::path::Path::new("/proc/sbcd-test.mcap"), false).is_err());
    }

    let mut bad_scene = scene.clone();
    bad_scene.contacts.rows[2][1] = Some(5);
    let err = McapObserver::create(dir.join("scene.mcap"), false, bad_scene, &info).unwrap_err();
    assert!(
        matches!(err, McapLogError::InvalidScene { ref field, .. } if field == "contacts[2][1]"),
        "{err}"
    );
    assert!(!dir.join("scene.mcap").exists());
    let mut tilted = scene.clone();
    tilted.surfaces[0].normal *= 2.0;
    let err = AnimationWriter::create(dir.join("scene.mcap"), false, tilted, &info).unwrap_err();
    assert!(
        matches!(err, McapLogError::InvalidScene { ref field, .. } if field == "surfaces[0].normal"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}
