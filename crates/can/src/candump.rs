//! `candump -L` log lines: `(seconds.micros) IFACE ID#DATA`, `ID##<flags>DATA` for CAN FD.
//! The format can-utils' `canplayer`/`log2asc`, python-can and cantools read.

use std::fmt::Write as _;
use std::io::{self, Write};

use dct_signals::Frame;

/// Appends one log line (without newline) to `out`.
pub fn format_line(out: &mut String, timestamp_ns: u64, iface: &str, frame: &Frame) {
    let secs = timestamp_ns / 1_000_000_000;
    let micros = (timestamp_ns % 1_000_000_000) / 1_000;
    let _ = write!(out, "({secs:010}.{micros:06}) {iface} ");
    if frame.extended {
        let _ = write!(out, "{:08X}", frame.id & 0x1FFF_FFFF);
    } else {
        let _ = write!(out, "{:03X}", frame.id & 0x7FF);
    }
    out.push('#');
    if frame.fd {
        // Flags nibble: bit rate switch 0x1, error state indicator 0x2 (not modelled).
        let _ = write!(out, "#{:X}", u8::from(frame.brs));
    }
    for b in frame.data() {
        let _ = write!(out, "{b:02X}");
    }
}

/// A line that is not a `candump -L` data frame line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("not a candump -L frame line: {0}")]
pub struct ParseError(pub String);

/// A parsed log line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogLine {
    pub timestamp_ns: u64,
    pub iface: String,
    pub frame: Frame,
}

/// Parses one `candump -L` line (data frames, classic or FD).
pub fn parse_line(line: &str) -> Result<LogLine, ParseError> {
    let bad = |why: &str| ParseError(format!("{why}: {line:?}"));
    let mut parts = line.split_whitespace();
    let (ts, iface, body) = match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(ts), Some(iface), Some(body), None) => (ts, iface, body),
        _ => return Err(bad("expected three fields")),
    };
    let ts = ts
        .strip_prefix('(')
        .and_then(|t| t.strip_suffix(')'))
        .ok_or_else(|| bad("timestamp not in parentheses"))?;
    let (secs, frac) = ts
        .split_once('.')
        .ok_or_else(|| bad("timestamp without '.'"))?;
    if frac.is_empty() || frac.len() > 9 || !frac.bytes().all(|b| b.is_ascii_digit()) {
        return Err(bad("timestamp fraction"));
    }
    let secs: u64 = secs.parse().map_err(|_| bad("timestamp seconds"))?;
    let frac_ns: u64 = format!("{frac:0<9}")
        .parse()
        .map_err(|_| bad("timestamp fraction"))?;
    let timestamp_ns = secs
        .checked_mul(1_000_000_000)
        .and_then(|s| s.checked_add(frac_ns))
        .ok_or_else(|| bad("timestamp too large"))?;

    let (id_text, rest) = body.split_once('#').ok_or_else(|| bad("no '#'"))?;
    let (fd, brs, data_text) = match rest.strip_prefix('#') {
        Some(fd_rest) => {
            let mut chars = fd_rest.chars();
            let flags = chars
                .next()
                .and_then(|c| c.to_digit(16))
                .ok_or_else(|| bad("CAN FD flags"))?;
            (true, flags & 0x1 != 0, chars.as_str())
        }
        None => (false, false, rest),
    };
    if id_text.is_empty() || id_text.len() > 8 || !id_text.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(bad("identifier"));
    }
    let id = u32::from_str_radix(id_text, 16).map_err(|_| bad("identifier"))?;
    // candump writes 3 digits for standard and 8 for extended identifiers.
    let extended = id_text.len() > 3;
    if data_text.len() % 2 != 0 || !data_text.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(bad("data"));
    }
    let mut data = [0u8; 64];
    let len = data_text.len() / 2;
    if len > data.len() {
        return Err(bad("data too long"));
    }
    for (i, d) in data.iter_mut().take(len).enumerate() {
        *d = u8::from_str_radix(&data_text[2 * i..2 * i + 2], 16).map_err(|_| bad("data"))?;
    }
    let mut frame = Frame::new(id, extended, fd, &data[..len]).map_err(|e| bad(&e.to_string()))?;
    frame.brs = brs;
    Ok(LogLine {
        timestamp_ns,
        iface: iface.to_string(),
        frame,
    })
}

/// Writes log lines to any `Write`, reusing one line buffer.
pub struct CandumpWriter<W: Write> {
    out: io::BufWriter<W>,
    line: String,
}

impl<W: Write> CandumpWriter<W> {
    pub fn new(out: W) -> Self {
        Self {
            out: io::BufWriter::new(out),
            line: String::with_capacity(200),
        }
    }

    pub fn write(&mut self, timestamp_ns: u64, iface: &str, frame: &Frame) -> io::Result<()> {
        self.line.clear();
        format_line(&mut self.line, timestamp_ns, iface, frame);
        self.line.push('\n');
        self.out.write_all(self.line.as_bytes())
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn formats_like_candump() {
        let mut s = String::new();
        let f = Frame::new(
            0x1A0,
            false,
            false,
            &[0, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77],
        )
        .unwrap();
        format_line(&mut s, 1_700_000_000_000_100_000, "vcan0", &f);
        assert_eq!(s, "(1700000000.000100) vcan0 1A0#0011223344556677");
        s.clear();
        let mut f = Frame::new(0x1234567, true, true, &[0xAB; 12]).unwrap();
        f.brs = true;
        format_line(&mut s, 1_500_000, "can1", &f);
        assert_eq!(
            s,
            "(0000000000.001500) can1 01234567##1ABABABABABABABABABABABAB"
        );
        s.clear();
        format_line(
            &mut s,
            0,
            "vcan0",
            &Frame::new(0x7, false, false, &[]).unwrap(),
        );
        assert_eq!(s, "(0000000000.000000) vcan0 007#");
    }

    #[test]
    fn rejects_garbage() {
        for line in [
            "",
            "(1.0) vcan0",
            "1.0 vcan0 123#00",
            "(1.0) vcan0 123#0",
            "(1.x) v 1#00",
            "(1.0) v 123456789#00",
            "(1.0) v 800#00",
            "(1.0) v 123##G00",
            "(1.0) v 123#R",
        ] {
            assert!(parse_line(line).is_err(), "{line:?}");
        }
    }

    proptest! {
        /// Whatever a frame holds, its line parses back to the same frame and time (µs).
        #[test]
        fn lines_round_trip(id in 0u32..0x2000_0000, ext in any::<bool>(), fd in any::<bool>(),
                            brs in any::<bool>(), data in prop::collection::vec(any::<u8>(), 0..=64),
                            ts_us in 0u64..4_000_000_000_000_000) {
            let id = if ext { id } else { id & 0x7FF };
            let len = if fd { [0, 1, 8, 12, 16, 20, 24, 32, 48, 64].into_iter().filter(|&l| l <= data.len()).max().unwrap_or(0) }
                      else { data.len().min(8) };
            let mut frame = Frame::new(id, ext, fd, &data[..len]).unwrap();
            frame.brs = fd && brs;
            let mut s = String::new();
            format_line(&mut s, ts_us * 1000, "vcan0", &frame);
            let back = parse_line(&s).unwrap();
            prop_assert_eq!(back.frame, frame);
            prop_assert_eq!(back.timestamp_ns, ts_us * 1000);
            prop_assert_eq!(back.iface, "vcan0");
        }

        /// Arbitrary text never panics the parser.
        #[test]
        fn arbitrary_lines_never_panic(line in ".{0,120}") {
            let _ = parse_line(&line);
        }
    }
}
