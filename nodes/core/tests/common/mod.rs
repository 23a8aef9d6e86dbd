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
        eprintln!(
            "SKIPPED: {} is absent (the real IRMA 4U data lives in ../shared, never in the repo)",
            dir.display()
        );
        None
    }
}
