//! The README's commands work as written: every `demray ...` line of its shell blocks runs,
//! in order, in a fresh folder that holds the project's `assets` and `tests` folders, with
//! `demray` on the PATH. Lines that open the viewer's window need a display and are the
//! viewer tests' to check; they are listed, not run.
#![cfg(all(feature = "cli", feature = "video"))]

use std::path::{Path, PathBuf};
use std::process::Command;

const README: &str = include_str!("../README.md");

/// The commands of the README's `sh` blocks, a continued line joined to the next, comments
/// and blank lines left out.
fn commands() -> Vec<String> {
    let mut commands = Vec::new();
    let mut in_block = false;
    let mut pending = String::new();
    for line in README.lines() {
        let trimmed = line.trim();
        if trimmed.starts_with("```") {
            in_block = trimmed == "```sh";
            continue;
        }
        if !in_block {
            continue;
        }
        let code = match trimmed.find(" #") {
            Some(at) => trimmed[..at].trim_end(),
            None if trimmed.starts_with('#') => "",
            None => trimmed,
        };
        match code.strip_suffix('\\') {
            Some(start) => pending += start,
            None => {
                pending += code;
                if !pending.trim().is_empty() {
                    commands.push(std::mem::take(&mut pending).trim().to_owned());
                }
                pending.clear();
            }
        }
    }
    commands
}

/// A folder for the commands' outputs, with the project's inputs reachable by the README's
/// relative paths and `demray` on the PATH.
fn workspace() -> (PathBuf, String) {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("readme");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("bin")).unwrap();
    let project = Path::new(env!("CARGO_MANIFEST_DIR"));
    for linked in ["assets", "tests"] {
        std::os::unix::fs::symlink(project.join(linked), dir.join(linked)).unwrap();
    }
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_demray"), dir.join("bin/demray")).unwrap();
    let path = format!(
        "{}:{}",
        dir.join("bin").display(),
        std::env::var("PATH").unwrap_or_default()
    );
    (dir, path)
}

#[test]
fn every_command_of_the_readme_runs_as_written() {
    let commands = commands();
    let (dir, path) = workspace();
    let (mut ran, mut left) = (Vec::new(), Vec::new());
    for command in &commands {
        if command.starts_with("cargo ") {
            continue; // the two commands this test is run by
        }
        assert!(
            command.starts_with("demray"),
            "not a demray command: {command}"
        );
        let opens_window = command == "demray" || command.starts_with("demray view");
        if opens_window {
            left.push(command.clone());
            continue;
        }
        let out = Command::new("sh")
            .arg("-c")
            .arg(command)
            .current_dir(&dir)
            .env("PATH", &path)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{command}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        ran.push(command.clone());
    }
    eprintln!(
        "ran {} commands; left to the viewer tests: {left:?}",
        ran.len()
    );
    // The quick start names each subcommand; a README that lost its examples fails here.
    for subcommand in [
        "render",
        "hillshade",
        "skyview",
        "animate",
        "bench",
        "info",
        "--help",
    ] {
        assert!(
            ran.iter()
                .any(|c| c.split_whitespace().nth(1) == Some(subcommand)),
            "no `demray {subcommand}` was run: {ran:?}"
        );
    }
    // What the scene files' section promises of the first two of its commands.
    let same = |a: &str, b: &str| {
        std::fs::read(dir.join(a)).unwrap() == std::fs::read(dir.join(b)).unwrap()
    };
    assert!(
        same("a.png", "b.png"),
        "a scene file renders the same PNG again"
    );
    assert!(!same("a.png", "c.png"), "another sun renders another PNG");
}

/// The README's figures of speed and error are the benches', not copies that drift: every
/// number in its "Speed and error" table stands in a results file that section links to.
#[test]
fn the_readmes_speed_table_is_in_the_bench_results_it_cites() {
    let section = README
        .split("## Speed and error")
        .nth(1)
        .expect("a Speed and error section")
        .split("\n## ")
        .next()
        .unwrap();
    let project = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cited: Vec<String> = section
        .split("](")
        .skip(1)
        .filter_map(|link| link.split(')').next())
        .filter(|link| link.ends_with(".md"))
        .map(|link| std::fs::read_to_string(project.join(link)).unwrap())
        .collect();
    assert!(!cited.is_empty(), "the section cites no results file");
    let mut figures = 0;
    for row in section.lines().filter(|l| l.starts_with('|')) {
        for cell in row.split('|').skip(2) {
            let number = cell.trim().trim_matches('*').trim();
            let value = number.trim_end_matches(" ms").trim_end_matches(" %");
            if value.is_empty() || value.parse::<f64>().is_err() {
                continue;
            }
            // In the results' tables a figure stands alone in its cell.
            let in_a_file = cited.iter().any(|text| {
                text.contains(&format!("| {value} ")) || text.contains(&format!(" {value} ms"))
            });
            assert!(
                in_a_file,
                "{number} (in {row:?}) is in no cited results file"
            );
            figures += 1;
        }
    }
    assert!(figures >= 10, "only {figures} figures in the table");
}
