//! Test helpers: decode a written PNG and look at its pixels.

use std::collections::HashSet;
use std::path::Path;

/// A decoded picture, 8-bit RGB.
pub(crate) struct Picture {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<[u8; 3]>,
}

/// Decode `path` (panics in tests only: a broken PNG is a failed test).
pub(crate) fn decode(path: &Path) -> Picture {
    let file = std::fs::File::open(path).expect("PNG exists");
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder.read_info().expect("PNG header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("PNG data");
    let channels = info.color_type.samples();
    assert!(
        channels >= 3,
        "expected colour PNG, got {:?}",
        info.color_type
    );
    let rgb = buf[..info.buffer_size()]
        .chunks(channels)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    Picture {
        width: info.width,
        height: info.height,
        rgb,
    }
}

/// Number of different colours in the picture.
pub(crate) fn distinct_colours(p: &Picture) -> usize {
    p.rgb.iter().collect::<HashSet<_>>().len()
}

/// Number of pixels within `tol` (per channel) of `colour`.
pub(crate) fn count_near(p: &Picture, colour: [u8; 3], tol: u8) -> usize {
    p.rgb
        .iter()
        .filter(|c| (0..3).all(|i| c[i].abs_diff(colour[i]) <= tol))
        .count()
}

/// Where a test writes its pictures: a fresh temporary folder, or the folder named by
/// `DCT_REPORT_KEEP_PNG` so a person can look at them afterwards.
pub(crate) struct OutDir {
    _tmp: Option<tempfile::TempDir>,
    path: std::path::PathBuf,
}

impl OutDir {
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }
}

pub(crate) fn out_dir() -> OutDir {
    match std::env::var_os("DCT_REPORT_KEEP_PNG") {
        Some(dir) => {
            let path = std::path::PathBuf::from(dir);
            std::fs::create_dir_all(&path).expect("create DCT_REPORT_KEEP_PNG folder");
            OutDir { _tmp: None, path }
        }
        None => {
            let tmp = tempfile::tempdir().expect("tempdir");
            OutDir {
                path: tmp.path().to_path_buf(),
                _tmp: Some(tmp),
            }
        }
    }
}
