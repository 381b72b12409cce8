//! The font of every plot: DejaVu Sans, embedded in the binary (`fonts/DejaVuSans.ttf`, licence
//! in `fonts/LICENSE-DejaVu`), so that plots have text on a machine without any system font.
//! A TTF file can be given instead; nothing searches the system's fonts.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::style::FontStyle;

/// The font family name the plots register their font under and draw every text with.
pub const FONT_FAMILY: &str = "ptswarm-sans";

/// DejaVu Sans 2.37 (Bitstream Vera licence, DejaVu changes in the public domain).
pub static EMBEDDED_FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");

/// Where the registered font came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FontSource {
    /// The TTF file given to [`register_font`].
    File(PathBuf),
    /// [`EMBEDDED_FONT`].
    Embedded,
}

/// Registers the font of [`FONT_FAMILY`] once per process: `preferred` if it is a readable TTF,
/// else [`EMBEDDED_FONT`]. Returns where it came from, or `None` if no font could be registered
/// (plots are then drawn without text). Later calls return the first call's answer.
pub fn register_font(preferred: Option<&Path>) -> Option<&'static FontSource> {
    static REGISTERED: OnceLock<Option<FontSource>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let from_file = preferred.and_then(|path| {
                let bytes = std::fs::read(path).ok()?;
                // plotters keeps a `&'static [u8]`; the font lives as long as the process.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, bytes)
                    .ok()
                    .map(|()| FontSource::File(path.to_path_buf()))
            });
            from_file.or_else(|| {
                plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, EMBEDDED_FONT)
                    .ok()
                    .map(|()| FontSource::Embedded)
            })
        })
        .as_ref()
}
