//! `bag_dump`: prints a bag's messages one per line, for tests and quick looks, reading an
//! unfinished (killed) recording up to its last complete chunk.
//!
//! Each line is tab-separated: `topic`, `log_time` ns, `publish_time` ns, the CDR bytes in
//! hex, then for StateEstimate `stamp_ns position velocity tilt tilt_rate` and for
//! VoltageCommand `stamp_ns voltage saturated`, for AppliedDisturbance `stamp_ns value`
//! (floats printed so they parse back exactly).
//! The last line is `end<TAB>complete<TAB>N` or `end<TAB>cut<TAB>N<TAB>reason` (exit status 1).
//! With `--schemas` it prints only one line per topic: `schema`, `topic`, `type`, and the
//! ros2msg schema text with `\`, tab and newline escaped as `\\`, `\t`, `\n`.
//! A `.mcap` file without its end (a killed recorder) is read with the `mcap` crate record by
//! record, every message before the first unreadable record, so what a crash kept can be
//! counted independently of `balancebot bag recover`.

use balancebot_msgs::{AppliedDisturbance, RosMessage, StateEstimate, VoltageCommand, cdr};
use clap::Parser;
use rosbag::Bag;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// Print a bag's messages, one per line (tab-separated).
#[derive(Parser, Debug)]
#[command(name = "bag_dump", version)]
struct Options {
    /// Bag folder or .mcap file (an unfinished one is read up to its last complete chunk).
    bag: PathBuf,
    /// Only these topics (absolute names).
    #[arg(long, num_args = 1..)]
    topics: Vec<String>,
    /// Print each topic's type and schema text instead of the messages.
    #[arg(long)]
    schemas: bool,
}

fn fields(type_name: &str, data: &[u8]) -> String {
    match type_name {
        StateEstimate::TYPE_NAME => match cdr::decode::<StateEstimate>(data) {
            Ok(s) => format!(
                "\t{}\t{:?}\t{:?}\t{:?}\t{:?}",
                s.header.stamp.as_nanos(),
                s.position,
                s.velocity,
                s.tilt,
                s.tilt_rate
            ),
            Err(e) => format!("\tundecodable: {e}"),
        },
        VoltageCommand::TYPE_NAME => match cdr::decode::<VoltageCommand>(data) {
            Ok(c) => format!(
                "\t{}\t{:?}\t{}",
                c.header.stamp.as_nanos(),
                c.voltage,
                c.saturated
            ),
            Err(e) => format!("\tundecodable: {e}"),
        },
        AppliedDisturbance::TYPE_NAME => match cdr::decode::<AppliedDisturbance>(data) {
            Ok(d) => format!("\t{}\t{:?}", d.header.stamp.as_nanos(), d.value),
            Err(e) => format!("\tundecodable: {e}"),
        },
        _ => String::new(),
    }
}

/// One output line.
fn line(topic: &str, type_name: &str, log_time: u64, publish_time: u64, data: &[u8]) -> String {
    let mut hex = String::with_capacity(data.len() * 2);
    for byte in data {
        let _ = write!(hex, "{byte:02x}");
    }
    format!(
        "{topic}\t{log_time}\t{publish_time}\t{hex}{}",
        fields(type_name, data)
    )
}

/// Every message of an unfinished `.mcap` file before the first unreadable record.
fn read_unfinished(
    path: &std::path::Path,
    mut on_message: impl FnMut(&str, &str, u64, u64, &[u8]) -> Result<(), String>,
) -> Result<(), String> {
    use mcap::records::Record;
    use std::collections::HashMap;
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let records = mcap::read::ChunkFlattener::new_with_options(
        &bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    )
    .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: HashMap<u16, (String, String)> = HashMap::new();
    for record in records {
        match record.map_err(|e| format!("{}: cut: {e}", path.display()))? {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            Record::Channel(channel) => {
                let type_name = schemas.get(&channel.schema_id).cloned().unwrap_or_default();
                channels.insert(channel.id, (channel.topic, type_name));
            }
            Record::Message { header, data } => {
                let (topic, type_name) = channels
                    .get(&header.channel_id)
                    .cloned()
                    .unwrap_or_default();
                on_message(
                    &topic,
                    &type_name,
                    header.log_time,
                    header.publish_time,
                    &data,
                )?;
            }
            _ => {}
        }
    }
    Err(format!("{}: no end magic", path.display()))
}

fn escape(text: &str) -> String {
    text.replace('\\', "\\\\")
        .replace('\t', "\\t")
        .replace('\n', "\\n")
}

/// `--schemas`: one line per topic.
fn print_schemas(options: &Options) -> ExitCode {
    let contents = match Bag::open(&options.bag).and_then(|bag| bag.contents()) {
        Ok(contents) => contents,
        Err(e) => {
            eprintln!("bag_dump: {e}");
            return ExitCode::FAILURE;
        }
    };
    for topic in &contents.topics {
        if options.topics.is_empty() || options.topics.contains(&topic.name) {
            println!(
                "schema\t{}\t{}\t{}",
                topic.name,
                topic.type_name,
                escape(&topic.schema_text)
            );
        }
    }
    ExitCode::SUCCESS
}

fn main() -> ExitCode {
    let options = Options::parse();
    if options.schemas {
        return print_schemas(&options);
    }
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut count: u64 = 0;
    // `print` borrows `out` and `count` until its last use, before the end line below
    let mut print = |topic: &str, type_name: &str, log_time, publish_time, data: &[u8]| {
        if !options.topics.is_empty() && !options.topics.iter().any(|t| t == topic) {
            return Ok(());
        }
        count += 1;
        writeln!(
            out,
            "{}",
            line(topic, type_name, log_time, publish_time, data)
        )
        .map_err(|e| e.to_string())
    };
    let result = match Bag::open(&options.bag) {
        Ok(bag) => bag
            .read(|topic, message| {
                print(
                    &topic.name,
                    &topic.type_name,
                    message.log_time,
                    message.publish_time,
                    message.data,
                )
            })
            .map(|_| ())
            .map_err(|e| e.to_string()),
        Err(e) if matches!(e.problem, rosbag::Problem::Truncated(_)) && options.bag.is_file() => {
            read_unfinished(&options.bag, &mut print)
        }
        Err(e) => Err(e.to_string()),
    };
    let status = match result {
        Ok(()) => {
            let _ = writeln!(out, "end\tcomplete\t{count}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            let _ = writeln!(out, "end\tcut\t{count}\t{e}");
            ExitCode::FAILURE
        }
    };
    let _ = out.flush();
    status
}
