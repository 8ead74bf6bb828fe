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

use dct_model::DriveLineOutputs;
use dct_signals::Frame;
use std::fmt::Write as _;
use std::io::{self, BufRead, Write};
use std::path::Path;

/// File name of the journal in a run directory.
pub const JOURNAL_FILE: &str = "journal.txt";
/// First line of every journal.
pub const JOURNAL_MAGIC: &str = "dct-bench journal 1";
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
}

/// FNV-1a (64 bit) over 64-bit words: stable across Rust releases and platforms, unlike
/// `DefaultHasher`; not cryptographic, which a self-check does not need.
#[derive(Debug, Clone, Copy)]
pub struct Digest(u64);

impl Default for Digest {
    fn default() -> Self {
        Digest(0xcbf2_9ce4_8422_2325)
    }
}

impl Digest {
    pub fn word(&mut self, v: u64) {
        for b in v.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    pub fn f64(&mut self, v: f64) {
        self.word(v.to_bits());
    }
    pub fn finish(self) -> u64 {
        self.0
    }
}

/// Digest of one tick's plant outputs: every field, floats by `f64::to_bits`.
pub fn digest_outputs(o: &DriveLineOutputs) -> u64 {
    let mut d = Digest::default();
    d.f64(o.time_s);
    for v in o.speed_rad_s {
        d.f64(v);
    }
    for m in &o.mesh {
        d.f64(m.x_m);
        d.f64(m.xdot_m_s);
        d.f64(m.force_n);
        d.word(m.flank as u64);
        d.word(u64::from(m.impacts_drive));
        d.word(u64::from(m.impacts_back));
        d.f64(m.impact_speed_sum_m_s);
        d.f64(m.max_impact_speed_m_s);
        d.word(u64::from(m.drive_contact_substeps));
        d.word(u64::from(m.back_contact_substeps));
        d.word(u64::from(m.substeps));
        d.f64(m.max_contact_force_n);
    }
    for c in &o.clutch {
        d.f64(c.torque_nm);
        d.f64(c.slip_rad_s);
        d.f64(c.clamp_force_n);
        d.word(u64::from(c.stuck));
        d.f64(c.slip_energy_j);
    }
    for s in &o.synchro {
        d.word(s.state as u64);
        d.word(u64::from(s.gear));
        d.word(u64::from(s.engaged_gear));
        d.f64(s.fork_position_mm);
        d.f64(s.cone_torque_nm);
        d.word(u64::from(s.command_rejected));
    }
    d.f64(o.engine_torque_nm);
    d.f64(o.engine_mean_torque_nm);
    d.f64(o.engine_load);
    d.f64(o.output_torque_nm);
    d.f64(o.road_load_nm);
    d.f64(o.vehicle_speed_m_s);
    d.f64(o.oil_temperature_c);
    d.f64(o.energy.work_in_j);
    d.f64(o.energy.dissipated_j);
    d.f64(o.energy.kinetic_j);
    d.f64(o.energy.elastic_j);
    d.finish()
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
    pending_first: u64,
    next_tick: u64,
    line: String,
}

impl<W: Write> JournalWriter<W> {
    pub fn new(mut out: W) -> io::Result<Self> {
        writeln!(out, "{JOURNAL_MAGIC}")?;
        Ok(JournalWriter {
            out,
            pending: Vec::with_capacity(DIGESTS_PER_LINE),
            pending_first: 0,
            next_tick: 0,
            line: String::with_capacity(80 + 17 * DIGESTS_PER_LINE),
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

    /// The digest of `tick`'s outputs; ticks come in order, none skipped.
    pub fn digest(&mut self, tick: u64, digest: u64) -> Result<(), JournalError> {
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
        self.pending.clear();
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
    /// Missing when the run did not end cleanly (the process was killed).
    pub end: Option<JournalEnd>,
}

impl Journal {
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
            let bad = |msg: String| JournalError::Parse { line: n, msg };
            if n == 1 {
                if line.trim() != JOURNAL_MAGIC {
                    return Err(bad(format!("expected {JOURNAL_MAGIC:?}, got {line:?}")));
                }
                continue;
            }
            if j.end.is_some() {
                return Err(bad("text after the end line".into()));
            }
            let mut parts = line.split_whitespace();
            let kind = parts.next().unwrap_or("");
            let tick = |t: Option<&str>| -> Result<u64, JournalError> {
                t.and_then(|t| t.parse().ok())
                    .ok_or_else(|| bad(format!("{kind}: tick missing or not a number")))
            };
            match kind {
                "F" => {
                    let t = tick(parts.next())?;
                    if let Some(&(last, _)) = j.frames.last() {
                        if t < last {
                            return Err(bad(format!("frame at tick {t} after tick {last}")));
                        }
                    }
                    let body = parts.next().ok_or_else(|| bad("F: frame missing".into()))?;
                    j.frames.push((t, parse_frame(body).map_err(bad)?));
                }
                "S" => {
                    if j.safe_state_tick.is_some() {
                        return Err(bad("second safe-state line".into()));
                    }
                    j.safe_state_tick = Some(tick(parts.next())?);
                }
                "D" => {
                    let first = tick(parts.next())?;
                    if first != j.digests.len() as u64 {
                        return Err(bad(format!(
                            "digests from tick {first}, expected tick {}",
                            j.digests.len()
                        )));
                    }
                    for h in parts.by_ref() {
                        let d = u64::from_str_radix(h, 16)
                            .map_err(|_| bad(format!("digest {h:?} is not hex")))?;
                        j.digests.push(d);
                    }
                }
                "E" => {
                    let ticks = tick(parts.next())?;
                    let dropped = tick(parts.next())?;
                    j.end = Some(JournalEnd { ticks, dropped });
                }
                "" => continue,
                other => return Err(bad(format!("unknown line kind {other:?}"))),
            }
            if parts.next().is_some() && kind != "D" {
                return Err(bad("trailing fields".into()));
            }
        }
        Ok(j)
    }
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
        let mut w = JournalWriter::new(Vec::new()).unwrap();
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
            w.digest(tick, d).unwrap();
        }
        assert!(matches!(
            w.digest(151, 0),
            Err(JournalError::OutOfOrder {
                expected: 150,
                got: 151
            })
        ));
        let bytes = w.finish(150, 0).unwrap();
        let j = Journal::parse(&bytes[..]).unwrap();
        assert_eq!(j.digests, digests);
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
        let text = "dct-bench journal 1\nD 0 00ff\nD 5 0011\n";
        match Journal::parse(text.as_bytes()) {
            Err(JournalError::Parse { line: 3, msg }) => assert!(msg.contains("tick 1"), "{msg}"),
            other => panic!("{other:?}"),
        }
        let text = "dct-bench journal 1\nF 9 100#00\nF 8 100#00\n";
        assert!(matches!(
            Journal::parse(text.as_bytes()),
            Err(JournalError::Parse { line: 3, .. })
        ));
        assert!(Journal::parse("not a journal\n".as_bytes()).is_err());
        let text = "dct-bench journal 1\nD 0 xyz\n";
        assert!(matches!(
            Journal::parse(text.as_bytes()),
            Err(JournalError::Parse { line: 2, .. })
        ));
    }

    #[test]
    fn the_digest_sees_a_one_ulp_change() {
        let mut o = DriveLineOutputs::default();
        let a = digest_outputs(&o);
        o.speed_rad_s[5] = f64::from_bits(o.speed_rad_s[5].to_bits() + 1);
        assert_ne!(digest_outputs(&o), a);
        o.speed_rad_s[5] = 0.0;
        assert_eq!(digest_outputs(&o), a);
        o.mesh[7].impacts_back = 1;
        assert_ne!(digest_outputs(&o), a);
    }
}
