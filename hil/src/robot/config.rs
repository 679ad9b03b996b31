//! The streamer-style configuration of a simulated arm, in the format of the dVRK's
//! sawSocketStreamer files (`streamerPSM1.json`): where to send state, which read
//! commands to stream, which write/void commands to accept, which events to emit.

use serde::Deserialize;
use std::net::{IpAddr, SocketAddr};
use std::path::Path;

/// Read commands the simulated arm can stream (the members of a state datagram).
pub const SUPPORTED_READS: &[&str] = &[
    "measured_cp",
    "measured_js",
    "setpoint_cp",
    "setpoint_js",
    "jaw/measured_js",
    "jaw/setpoint_js",
    "spatial/measured_cf",
    "operating_state",
];
/// Write and void commands the simulated arm can execute.
pub const SUPPORTED_COMMANDS: &[&str] = &[
    "servo_cp",
    "servo_jp",
    "move_cp",
    "jaw/servo_jp",
    "state_command",
    "hold",
];
/// Events the simulated arm can emit.
pub const SUPPORTED_EVENTS: &[&str] = &["operating_state"];

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read streamer config {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("streamer config {path} is not valid JSON of the streamer's shape: {source}")]
    Parse {
        path: String,
        source: serde_json::Error,
    },
    #[error("streamer config {path}: {what}")]
    Invalid { path: String, what: String },
}

#[derive(Debug, Deserialize)]
struct NamedType {
    name: String,
    #[serde(rename = "type")]
    _type: Option<String>,
}

/// The raw file: `port` is a string in the dVRK's files, a number is accepted too.
#[derive(Debug, Deserialize)]
struct RawConfig {
    ip: String,
    port: serde_json::Value,
    #[serde(rename = "read-commands", default)]
    read_commands: Vec<NamedType>,
    #[serde(rename = "write-commands", default)]
    write_commands: Vec<NamedType>,
    #[serde(rename = "void-commands", default)]
    void_commands: Vec<NamedType>,
    #[serde(rename = "write-events", default)]
    write_events: Vec<String>,
}

/// A validated streamer configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamerConfig {
    /// Where state datagrams go (the client: the host's `--listen` address).
    pub destination: SocketAddr,
    pub read_commands: Vec<String>,
    /// Write and void commands together: both are accepted the same way on the wire.
    pub commands: Vec<String>,
    pub events: Vec<String>,
}

impl StreamerConfig {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses the JSON `text`; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let invalid = |what: String| ConfigError::Invalid {
            path: origin.to_string(),
            what,
        };
        let raw: RawConfig = serde_json::from_str(text).map_err(|source| ConfigError::Parse {
            path: origin.to_string(),
            source,
        })?;
        let ip: IpAddr = raw
            .ip
            .parse()
            .map_err(|_| invalid(format!("\"ip\" {:?} is not an IP address", raw.ip)))?;
        let port = match &raw.port {
            serde_json::Value::String(s) => s.parse::<u16>().ok(),
            serde_json::Value::Number(n) => n.as_u64().and_then(|p| u16::try_from(p).ok()),
            _ => None,
        }
        .ok_or_else(|| invalid(format!("\"port\" {} is not a UDP port", raw.port)))?;
        let check = |list: &[String], supported: &[&str], kind: &str| {
            for name in list {
                if !supported.contains(&name.as_str()) {
                    return Err(invalid(format!(
                        "{kind} {name:?} is not supported by the simulated PSM (supported: {})",
                        supported.join(", ")
                    )));
                }
            }
            Ok(())
        };
        let read_commands: Vec<String> = raw.read_commands.into_iter().map(|c| c.name).collect();
        let commands: Vec<String> = raw
            .write_commands
            .into_iter()
            .chain(raw.void_commands)
            .map(|c| c.name)
            .collect();
        check(&read_commands, SUPPORTED_READS, "read command")?;
        check(&commands, SUPPORTED_COMMANDS, "write/void command")?;
        check(&raw.write_events, SUPPORTED_EVENTS, "write event")?;
        if read_commands.is_empty() {
            return Err(invalid(
                "\"read-commands\" is empty: the arm would send nothing".into(),
            ));
        }
        Ok(Self {
            destination: SocketAddr::new(ip, port),
            read_commands,
            commands,
            events: raw.write_events,
        })
    }

    pub fn accepts(&self, command: &str) -> bool {
        self.commands.iter().any(|c| c == command)
    }

    pub fn emits(&self, event: &str) -> bool {
        self.events.iter().any(|e| e == event)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = include_str!("../../../docs/streamerPSM1.json");

    #[test]
    fn the_committed_sample_config_parses() {
        let c = StreamerConfig::parse(SAMPLE, "docs/streamerPSM1.json").unwrap();
        assert_eq!(c.destination, "127.0.0.1:48051".parse().unwrap());
        assert!(c.read_commands.iter().any(|r| r == "measured_cp"));
        assert!(c.accepts("servo_cp") && c.accepts("hold") && c.accepts("state_command"));
        assert!(c.emits("operating_state"));
    }

    #[test]
    fn bad_configs_name_the_problem() {
        let e = StreamerConfig::parse(r#"{"ip":"localhost","port":"1"}"#, "x.json").unwrap_err();
        assert!(e.to_string().contains("x.json") && e.to_string().contains("ip"));
        let e = StreamerConfig::parse(
            r#"{"ip":"127.0.0.1","port":"70000","read-commands":[{"name":"measured_cp","type":"t"}]}"#,
            "x.json",
        )
        .unwrap_err();
        assert!(e.to_string().contains("port"), "{e}");
        let e = StreamerConfig::parse(
            r#"{"ip":"127.0.0.1","port":1,"read-commands":[{"name":"measured_cv","type":"t"}]}"#,
            "x.json",
        )
        .unwrap_err();
        assert!(e.to_string().contains("measured_cv"), "{e}");
        assert!(matches!(
            StreamerConfig::parse("{", "x.json"),
            Err(ConfigError::Parse { .. })
        ));
    }
}
