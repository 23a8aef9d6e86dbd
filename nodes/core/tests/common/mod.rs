//! Shared by the integration tests: robot files of the repo and the real
//! data in ../shared (skipped with a message where absent).
#![allow(dead_code)]

use std::path::PathBuf;

use taut_core::model::{Robot, parse_robot};

pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub fn robot(name: &str) -> Robot {
    let path = repo_root()
        .join("params/robots")
        .join(format!("{name}.yaml"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    parse_robot(&text, &path.display().to_string()).unwrap_or_else(|e| panic!("{e}"))
}

/// `../shared/data/uacdpr-irma4u` beside the checkout (or $TAUT_SHARED_DIR/data/...).
pub fn irma_data() -> Option<PathBuf> {
    let shared = std::env::var_os("TAUT_SHARED_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("../shared"));
    let dir = shared.join("data/uacdpr-irma4u");
    if dir.is_dir() {
        Some(dir)
    } else {
        cannot_run(&format!(
            "{} is absent (the real IRMA 4U data lives in ../shared, never in the repo)",
            dir.display()
        ));
        None
    }
}

/// A test whose real part cannot run here (no network namespace, no
/// Python peer, no ../shared data): it fails where TAUT_REQUIRE_ALL=1 (CI
/// sets it), and elsewhere says SKIPPED and returns.
pub fn cannot_run(why: &str) {
    assert!(
        std::env::var("TAUT_REQUIRE_ALL").as_deref() != Ok("1"),
        "cannot run its real part: {why} (TAUT_REQUIRE_ALL=1)"
    );
    eprintln!("SKIPPED: {why}");
}
