//! The input journal of a real-time run (docs/design.md, "Determinism contract").
//!
//! The plant's output is a function of the config and the sequence of tick-stamped input
//! frames. The journal records exactly that sequence (every TCU frame applied, with the tick
//! it was applied at, and the tick the safe state was entered, if it was) plus a digest of
//! every tick's plant outputs, so `dct-bench replay` can re-simulate the run and check it
//! tick by tick. One text file, lines in the order written:
//!
//! ```text
//! dct-bench journal 1
//! F 1234 100#0011223344556677      frame applied at tick 1234 (candump body syntax)
//! S 5000                           safe state entered at tick 5000
//! D 0 9f3a...c1 77e0...02 ...      digests of ticks 0, 1, ... (up to 64 a line)
//! E 600000 0                       end: ticks run, records dropped (queue full)
//! ```

use dct_signals::Frame;
use std::fmt::Write as _;
use std::io::{self, BufRead, Write};
use std::path::Path;

/// File name of the journal in a run directory.
pub const JOURNAL_FILE: &str = "journal.txt";
/// First line of every journal: the format's version. Version 2 digests the whole
/// [`TickRecord`](crate::tick_record::TickRecord) (version 1 digested a hand-kept list of the
/// plant's outputs) and adds the field fingerprints; this bench reads version 2 only.
pub const JOURNAL_MAGIC: &str = "dct-bench journal 2";
/// The magic line prefix, whatever the version.
const MAGIC_PREFIX: &str = "dct-bench journal ";
/// Digests per `D` line.
pub const DIGESTS_PER_LINE: usize = 64;

#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("journal {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: io::Error,
    },
    #[error("journal line {line}: {msg}")]
    Parse { line: usize, msg: String },
    #[error("journal: digest for tick {got} written after tick {expected} was due")]
    OutOfOrder { expected: u64, got: u64 },
    #[error(
        "journal format {found:?}: this dct-bench reads {JOURNAL_MAGIC:?} only (the tick \
         record and its digest changed); re-record the run with this version"
    )]
    OldFormat { found: String },
}

/// The frame part of an `F` line, in `candump -L` body syntax: `ID#DATA`, `ID##<flags>DATA`.
pub fn format_frame(out: &mut String, f: &Frame) {
    if f.extended {
        let _ = write!(out, "{:08X}#", f.id & 0x1FFF_FFFF);
    } else {
        let _ = write!(out, "{:03X}#", f.id & 0x7FF);
    }
    if f.fd {
        let _ = write!(out, "#{:X}", u8::from(f.brs));
    }
    for b in f.data() {
        let _ = write!(out, "{b:02X}");
    }
}

fn hex_bytes(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) {
        return None;
    }
    (0..s.len())
        .step_by(2)
        .map(|i| s.get(i..i + 2).and_then(|h| u8::from_str_radix(h, 16).ok()))
        .collect()
}

/// Parses the frame part of an `F` line.
pub fn parse_frame(body: &str) -> Result<Frame, String> {
    let (id_text, rest) = body
        .split_once('#')
        .ok_or_else(|| format!("frame {body:?}: no '#'"))?;
    let extended = id_text.len() == 8;
    if !(id_text.len() == 3 || extended) {
        return Err(format!(
            "frame {body:?}: identifier must have 3 or 8 hex digits"
        ));
    }
    let id = u32::from_str_radix(id_text, 16).map_err(|_| format!("frame {body:?}: identifier"))?;
    let (fd, brs, data) = match rest.strip_prefix('#') {
        Some(fd_rest) => {
            let flags = fd_rest
                .get(..1)
                .and_then(|f| u8::from_str_radix(f, 16).ok())
                .ok_or_else(|| format!("frame {body:?}: FD flags"))?;
            (true, flags & 1 != 0, &fd_rest[1..])
        }
        None => (false, false, rest),
    };
    let payload = hex_bytes(data).ok_or_else(|| format!("frame {body:?}: payload hex"))?;
    let mut frame =
        Frame::new(id, extended, fd, &payload).map_err(|e| format!("frame {body:?}: {e}"))?;
    frame.brs = brs;
    Ok(frame)
}

/// Writes a journal as the run goes: frames and the safe state as they are applied, the
/// digests of ticks in order, the end line last.
pub struct JournalWriter<W: Write> {
    out: W,
    pending: Vec<u64>,
    /// The pending ticks' field fingerprints, `field_count` bytes each.
    pending_fields: Vec<u8>,
    field_count: usize,
    pending_first: u64,
    next_tick: u64,
    line: String,
}

impl<W: Write> JournalWriter<W> {
    /// A journal whose records have the fields `field_names` (the `fields` line: replay
    /// checks it against its own record before comparing a tick).
    pub fn new(mut out: W, field_names: &[String]) -> io::Result<Self> {
        writeln!(out, "{JOURNAL_MAGIC}")?;
        writeln!(
            out,
            "fields {} {}",
            field_names.len(),
            field_names.join(" ")
        )?;
        let field_count = field_names.len();
        Ok(JournalWriter {
            out,
            pending: Vec::with_capacity(DIGESTS_PER_LINE),
            pending_fields: Vec::with_capacity(DIGESTS_PER_LINE * field_count),
            field_count,
            pending_first: 0,
            next_tick: 0,
            line: String::with_capacity(80 + (17 + 2 * field_count + 1) * DIGESTS_PER_LINE),
        })
    }

    /// A frame applied to the plant's inputs at `tick`.
    pub fn frame(&mut self, tick: u64, frame: &Frame) -> io::Result<()> {
        self.line.clear();
        let _ = write!(self.line, "F {tick} ");
        format_frame(&mut self.line, frame);
        writeln!(self.out, "{}", self.line)
    }

    /// The safe state entered at `tick` (it holds from then on).
    pub fn safe_state(&mut self, tick: u64) -> io::Result<()> {
        writeln!(self.out, "S {tick}")
    }

    /// Ticks whose digest is still due.
    pub fn next_tick(&self) -> u64 {
        self.next_tick
    }

    /// The digest of `tick`'s record and its field fingerprints (as many as the `fields`
    /// line names); ticks come in order, none skipped.
    pub fn digest(&mut self, tick: u64, digest: u64, fields: &[u8]) -> Result<(), JournalError> {
        if tick != self.next_tick {
            return Err(JournalError::OutOfOrder {
                expected: self.next_tick,
                got: tick,
            });
        }
        if self.pending.is_empty() {
            self.pending_first = tick;
        }
        self.pending.push(digest);
        let n = self.field_count;
        self.pending_fields
            .extend((0..n).map(|i| fields.get(i).copied().unwrap_or(0)));
        self.next_tick += 1;
        if self.pending.len() == DIGESTS_PER_LINE {
            self.flush_digests().map_err(|source| JournalError::Io {
                path: "(writing)".into(),
                source,
            })?;
        }
        Ok(())
    }

    fn flush_digests(&mut self) -> io::Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        self.line.clear();
        let _ = write!(self.line, "D {}", self.pending_first);
        for d in &self.pending {
            let _ = write!(self.line, " {d:016x}");
        }
        writeln!(self.out, "{}", self.line)?;
        self.line.clear();
        let _ = write!(self.line, "P {}", self.pending_first);
        for tick in self.pending_fields.chunks(self.field_count.max(1)) {
            self.line.push(' ');
            for b in tick {
                let _ = write!(self.line, "{b:02x}");
            }
        }
        self.pending.clear();
        self.pending_fields.clear();
        writeln!(self.out, "{}", self.line)
    }

    /// Writes the end line: `ticks` run, `dropped` records lost to a full queue (a journal
    /// with drops cannot be replayed, and says so).
    pub fn finish(mut self, ticks: u64, dropped: u64) -> io::Result<W> {
        self.flush_digests()?;
        writeln!(self.out, "E {ticks} {dropped}")?;
        self.out.flush()?;
        Ok(self.out)
    }
}

/// The end line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JournalEnd {
    pub ticks: u64,
    pub dropped: u64,
}

/// A journal read back.
#[derive(Debug, Clone, Default)]
pub struct Journal {
    /// Frames in the order applied, each with its tick (non-decreasing).
    pub frames: Vec<(u64, Frame)>,
    pub safe_state_tick: Option<u64>,
    /// Digest of tick k at index k.
    pub digests: Vec<u64>,
    /// The record's field names (the `fields` line).
    pub field_names: Vec<String>,
    /// Field fingerprints of tick k at `k * field_names.len()..`.
    pub fingerprints: Vec<u8>,
    /// Missing when the run did not end cleanly (the process was killed).
    pub end: Option<JournalEnd>,
}

impl Journal {
    /// The field fingerprints of `tick` (empty when the journal has none for it).
    pub fn fingerprints_of(&self, tick: u64) -> &[u8] {
        let w = self.field_names.len();
        let start = tick as usize * w;
        self.fingerprints.get(start..start + w).unwrap_or(&[])
    }

    pub fn read(path: &Path) -> Result<Journal, JournalError> {
        let file = std::fs::File::open(path).map_err(|source| JournalError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Journal::parse(io::BufReader::new(file)).map_err(|e| match e {
            JournalError::Io { source, .. } => JournalError::Io {
                path: path.display().to_string(),
                source,
            },
            other => other,
        })
    }

    pub fn parse<R: BufRead>(r: R) -> Result<Journal, JournalError> {
        let mut j = Journal::default();
        for (i, line) in r.lines().enumerate() {
            let n = i + 1;
            let line = line.map_err(|source| JournalError::Io {
                path: String::new(),
                source,
            })?;
            if n == 1 {
                check_magic(&line)?;
            } else {
                j.apply_line(&line)
                    .map_err(|msg| JournalError::Parse { line: n, msg })?;
            }
        }
        Ok(j)
    }

    /// Adds one line after the magic to what has been read.
    fn apply_line(&mut self, line: &str) -> Result<(), String> {
        if self.end.is_some() {
            return Err("text after the end line".into());
        }
        let mut parts = line.split_whitespace();
        let kind = parts.next().unwrap_or("");
        let tick = |t: Option<&str>| -> Result<u64, String> {
            t.and_then(|t| t.parse().ok())
                .ok_or_else(|| format!("{kind}: tick missing or not a number"))
        };
        match kind {
            "F" => {
                let t = tick(parts.next())?;
                self.push_frame(t, parts.next())?;
            }
            "S" => {
                if self.safe_state_tick.is_some() {
                    return Err("second safe-state line".into());
                }
                self.safe_state_tick = Some(tick(parts.next())?);
            }
            "D" => {
                let first = tick(parts.next())?;
                self.push_digests(first, &mut parts)?;
            }
            "fields" => {
                let count = tick(parts.next())?;
                self.field_names = parts.by_ref().map(String::from).collect();
                if self.field_names.len() as u64 != count {
                    return Err(format!(
                        "fields: {count} announced, {} named",
                        self.field_names.len()
                    ));
                }
            }
            "P" => {
                let first = tick(parts.next())?;
                self.push_fingerprints(first, &mut parts)?;
            }
            "E" => {
                let ticks = tick(parts.next())?;
                let dropped = tick(parts.next())?;
                self.end = Some(JournalEnd { ticks, dropped });
            }
            "" => return Ok(()),
            other => return Err(format!("unknown line kind {other:?}")),
        }
        if parts.next().is_some() && !matches!(kind, "D" | "P" | "fields") {
            return Err("trailing fields".into());
        }
        Ok(())
    }

    /// An `F` line: a frame applied at tick `t` (ticks never go back).
    fn push_frame(&mut self, t: u64, body: Option<&str>) -> Result<(), String> {
        if let Some(&(last, _)) = self.frames.last() {
            if t < last {
                return Err(format!("frame at tick {t} after tick {last}"));
            }
        }
        let body = body.ok_or_else(|| "F: frame missing".to_string())?;
        self.frames.push((t, parse_frame(body)?));
        Ok(())
    }

    /// A `D` line: the digests (hex) of the ticks from `first`, which must follow the last.
    fn push_digests<'a>(
        &mut self,
        first: u64,
        hex: impl Iterator<Item = &'a str>,
    ) -> Result<(), String> {
        if first != self.digests.len() as u64 {
            return Err(format!(
                "digests from tick {first}, expected tick {}",
                self.digests.len()
            ));
        }
        for h in hex {
            let d = u64::from_str_radix(h, 16).map_err(|_| format!("digest {h:?} is not hex"))?;
            self.digests.push(d);
        }
        Ok(())
    }

    /// A `P` line: the field fingerprints of the ticks from `first`, one hex word a tick.
    fn push_fingerprints<'a>(
        &mut self,
        first: u64,
        hex: impl Iterator<Item = &'a str>,
    ) -> Result<(), String> {
        let width = self.field_names.len();
        if first * width as u64 != self.fingerprints.len() as u64 {
            return Err(format!("fingerprints from tick {first} out of order"));
        }
        for h in hex {
            let bytes = hex_bytes(h)
                .filter(|b| b.len() == width)
                .ok_or_else(|| format!("fingerprints {h:?}: not {width} hex bytes"))?;
            self.fingerprints.extend(bytes);
        }
        Ok(())
    }
}

/// The first line: this format's magic, or a clear word that the journal is of an older one.
fn check_magic(line: &str) -> Result<(), JournalError> {
    let magic = line.trim();
    if magic == JOURNAL_MAGIC {
        return Ok(());
    }
    if magic.starts_with(MAGIC_PREFIX) {
        return Err(JournalError::OldFormat {
            found: magic.to_string(),
        });
    }
    Err(JournalError::Parse {
        line: 1,
        msg: format!("expected {JOURNAL_MAGIC:?}, got {line:?}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_frames() -> Vec<Frame> {
        vec![
            Frame::new(0x100, false, false, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap(),
            Frame::new(0x1ABCDE, true, false, &[]).unwrap(),
            {
                let mut f = Frame::new(0x280, false, true, &[0xAA; 12]).unwrap();
                f.brs = true;
                f
            },
        ]
    }

    #[test]
    fn frames_round_trip_through_the_text_form() {
        for f in sample_frames() {
            let mut s = String::new();
            format_frame(&mut s, &f);
            assert_eq!(parse_frame(&s).unwrap(), f, "{s}");
        }
        assert!(parse_frame("100#0").is_err());
        assert!(parse_frame("1000#00").is_err());
        assert!(parse_frame("100##Z00").is_err());
        assert!(
            parse_frame("100#001122334455667788").is_err(),
            "9 bytes classic"
        );
    }

    #[test]
    fn a_written_journal_reads_back_entry_for_entry() {
        let frames = sample_frames();
        let names = vec!["tick".to_string(), "outputs.time_s".to_string()];
        let mut w = JournalWriter::new(Vec::new(), &names).unwrap();
        let mut digests = Vec::new();
        for tick in 0..150u64 {
            if tick % 40 == 3 {
                w.frame(tick, &frames[(tick % 3) as usize]).unwrap();
            }
            if tick == 77 {
                w.safe_state(tick).unwrap();
            }
            let d = tick.wrapping_mul(0x9E37_79B9_7F4A_7C15);
            digests.push(d);
            w.digest(tick, d, &[tick as u8, 0xA5]).unwrap();
        }
        assert!(matches!(
            w.digest(151, 0, &[]),
            Err(JournalError::OutOfOrder {
                expected: 150,
                got: 151
            })
        ));
        let bytes = w.finish(150, 0).unwrap();
        let j = Journal::parse(&bytes[..]).unwrap();
        assert_eq!(j.digests, digests);
        assert_eq!(j.field_names, names);
        assert_eq!(j.fingerprints_of(77), &[77, 0xA5]);
        assert_eq!(j.fingerprints_of(149), &[149, 0xA5]);
        assert!(j.fingerprints_of(150).is_empty());
        assert_eq!(j.safe_state_tick, Some(77));
        assert_eq!(
            j.end,
            Some(JournalEnd {
                ticks: 150,
                dropped: 0
            })
        );
        let ticks: Vec<u64> = j.frames.iter().map(|(t, _)| *t).collect();
        assert_eq!(ticks, vec![3, 43, 83, 123]);
        assert_eq!(j.frames[1].1, frames[1]);
    }

    #[test]
    fn bad_lines_are_errors_naming_the_line() {
        let text = "dct-bench journal 2\nD 0 00ff\nD 5 0011\n";
        match Journal::parse(text.as_bytes()) {
            Err(JournalError::Parse { line: 3, msg }) => assert!(msg.contains("tick 1"), "{msg}"),
            other => panic!("{other:?}"),
        }
        let text = "dct-bench journal 2\nF 9 100#00\nF 8 100#00\n";
        assert!(matches!(
            Journal::parse(text.as_bytes()),
            Err(JournalError::Parse { line: 3, .. })
        ));
        assert!(Journal::parse("not a journal\n".as_bytes()).is_err());
        let text = "dct-bench journal 2\nD 0 xyz\n";
        assert!(matches!(
            Journal::parse(text.as_bytes()),
            Err(JournalError::Parse { line: 2, .. })
        ));
    }

    #[test]
    fn a_journal_of_the_old_format_is_refused_saying_so() {
        let text = "dct-bench journal 1\nD 0 00ff\nE 1 0\n";
        let e = Journal::parse(text.as_bytes()).unwrap_err();
        assert!(matches!(e, JournalError::OldFormat { .. }), "{e}");
        let msg = e.to_string();
        assert!(
            msg.contains("re-record") && msg.contains("journal 1"),
            "{msg}"
        );
    }
}
