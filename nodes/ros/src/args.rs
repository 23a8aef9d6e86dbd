//! `--ros-args` as ROS 2 defines them: `-r/--remap from:=to` (with `__node`
//! and `__ns`), `-p/--param name:=value`, `--params-file FILE`; a lone `--`
//! or `--ros-args`' end closes the section. Pure: takes the argv slice.

use std::path::PathBuf;

use thiserror::Error;

use crate::params::{ParamValue, parse_value};

#[derive(Debug, Clone, PartialEq, Error)]
pub enum ArgsError {
    #[error("--ros-args: `{flag}` needs a value")]
    MissingValue { flag: String },
    #[error("--ros-args: `{arg}` is not of the form name:=value")]
    NotAssignment { arg: String },
    #[error(
        "--ros-args: unknown flag `{flag}` (known: -r/--remap, -p/--param, --params-file, --log-level, -e/--enclave)"
    )]
    UnknownFlag { flag: String },
    #[error("--ros-args: {0}")]
    BadValue(String),
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct RosArgs {
    /// Topic and service remaps (from, to), in order.
    pub remaps: Vec<(String, String)>,
    /// `-r __node:=NAME`
    pub node_name: Option<String>,
    /// `-r __ns:=/NS`
    pub namespace: Option<String>,
    /// `-p name:=value`, applied after every params file.
    pub params: Vec<(String, ParamValue)>,
    pub params_files: Vec<PathBuf>,
    pub log_level: Option<String>,
}

/// Splits argv into the program's own arguments and its ROS arguments.
pub fn split_ros_args(argv: &[String]) -> Result<(Vec<String>, RosArgs), ArgsError> {
    let mut own = Vec::new();
    let mut ros = RosArgs::default();
    let mut it = argv.iter().peekable();
    while let Some(a) = it.next() {
        if a != "--ros-args" {
            own.push(a.clone());
            continue;
        }
        while let Some(flag) = it.next() {
            let mut value = |flag: &str| {
                it.next().cloned().ok_or(ArgsError::MissingValue {
                    flag: flag.to_string(),
                })
            };
            match flag.as_str() {
                "--" => break,
                "--ros-args" => continue,
                "-r" | "--remap" => {
                    let (from, to) = assignment(&value(flag)?)?;
                    match from.as_str() {
                        "__node" | "__name" => ros.node_name = Some(to),
                        "__ns" => ros.namespace = Some(to),
                        _ => ros.remaps.push((from, to)),
                    }
                }
                "-p" | "--param" => {
                    let (name, text) = assignment(&value(flag)?)?;
                    let v = parse_value(&text)
                        .map_err(|e| ArgsError::BadValue(format!("-p {name}:={text}: {e}")))?;
                    ros.params.push((name, v));
                }
                "--params-file" => ros.params_files.push(PathBuf::from(value(flag)?)),
                "--log-level" => ros.log_level = Some(value(flag)?),
                "-e" | "--enclave" => {
                    value(flag)?;
                }
                other => {
                    return Err(ArgsError::UnknownFlag {
                        flag: other.to_string(),
                    });
                }
            }
        }
    }
    Ok((own, ros))
}

fn assignment(s: &str) -> Result<(String, String), ArgsError> {
    match s.split_once(":=") {
        Some((a, b)) if !a.is_empty() => Ok((a.to_string(), b.to_string())),
        _ => Err(ArgsError::NotAssignment { arg: s.to_string() }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn argv(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn splits_own_and_ros_arguments() {
        let (own, ros) = split_ros_args(&argv(
            "taut base --verbose --ros-args -r __node:=base_2 -r __ns:=/fleet -r cmd:=/base_2/cmd -p rate:=500 \
             -p name:=left --params-file p.yaml --log-level debug -- --after",
        ))
        .unwrap();
        assert_eq!(own, argv("taut base --verbose --after"));
        assert_eq!(ros.node_name.as_deref(), Some("base_2"));
        assert_eq!(ros.namespace.as_deref(), Some("/fleet"));
        assert_eq!(
            ros.remaps,
            vec![("cmd".to_string(), "/base_2/cmd".to_string())]
        );
        assert_eq!(
            ros.params,
            vec![
                ("rate".into(), ParamValue::Integer(500)),
                ("name".into(), ParamValue::String("left".into()))
            ]
        );
        assert_eq!(ros.params_files, vec![PathBuf::from("p.yaml")]);
        assert_eq!(ros.log_level.as_deref(), Some("debug"));
    }

    #[test]
    fn bad_ros_arguments_are_named() {
        assert_eq!(
            split_ros_args(&argv("x --ros-args -p rate")).unwrap_err(),
            ArgsError::NotAssignment { arg: "rate".into() }
        );
        assert_eq!(
            split_ros_args(&argv("x --ros-args -r")).unwrap_err(),
            ArgsError::MissingValue { flag: "-r".into() }
        );
        assert!(matches!(
            split_ros_args(&argv("x --ros-args --frob")),
            Err(ArgsError::UnknownFlag { .. })
        ));
        let e = split_ros_args(&argv("x --ros-args -p v:=[1,")).unwrap_err();
        assert!(e.to_string().contains("-p v:=[1,"), "{e}");
    }
}
