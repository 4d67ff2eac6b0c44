//! The font of forcetrack's figures, embedded in the binary: plotters draws text with its
//! `ab_glyph` backend (pure Rust) from fonts registered in the process, so no system font
//! library (fontconfig, freetype) and no installed font is needed to build or to draw.
//!
//! The face is DejaVu Sans 2.37 (`assets/fonts/DejaVuSans.ttf`, the face fontconfig gave
//! `"sans-serif"` before, so the figures keep their look), under the Bitstream Vera and
//! Arev licences of `assets/fonts/LICENSE`. Call [`register`] before drawing any text; the
//! report's figures and the render overlay do.

use std::sync::Once;

use plotters::style::{FontStyle, register_font};

/// The bytes of DejaVu Sans (regular), `assets/fonts/DejaVuSans.ttf`.
pub const DEJAVU_SANS: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// The font families that forcetrack's figures name, each drawn with [`DEJAVU_SANS`]. A
/// figure that names a family not listed here fails to draw (plotters: `FontUnavailable`),
/// so a new family is added here. Bold and oblique styles fall back to the regular face.
pub const FAMILIES: &[&str] = &["sans-serif"];

/// Registers [`DEJAVU_SANS`] with plotters under each of [`FAMILIES`], once per process;
/// later calls return at once. Cheap: the font is parsed in place, not copied.
pub fn register() {
    static REGISTERED: Once = Once::new();
    REGISTERED.call_once(|| {
        for family in FAMILIES {
            // Fails only if the embedded file is not a font (the tests parse it); a figure
            // then fails to draw with plotters' `FontUnavailable`, so nothing goes unseen.
            let _ = register_font(family, FontStyle::Normal, DEJAVU_SANS);
        }
    });
}

#[cfg(test)]
mod tests {
    use plotters::style::{FontDesc, FontFamily};

    use super::*;

    #[test]
    fn embedded_font_parses() {
        assert!(register_font("forcetrack-test", FontStyle::Normal, DEJAVU_SANS).is_ok());
    }

    #[test]
    fn registered_families_lay_out_text() {
        register();
        register(); // idempotent
        for family in FAMILIES {
            for style in [FontStyle::Normal, FontStyle::Bold] {
                let font = FontDesc::new(FontFamily::Name(family), 14.0, style);
                let (w, h) = font.box_size("f_d = 50 N").expect("laid out");
                assert!(w > 40 && h > 5, "{family} {}: {w}×{h}", style.as_str());
            }
        }
        // The backend draws from registered fonts only, never from the system's.
        let unknown = FontDesc::new(FontFamily::Name("no-such-family"), 14.0, FontStyle::Normal);
        assert!(unknown.box_size("x").is_err());
    }
}
