//! Frames to files: PNG images, and H.264 MP4 through an ffmpeg pipe.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use crate::renderer::RenderError;

/// Writes an RGB8 image as PNG.
pub fn write_png(path: &Path, rgb: &[u8], width: u32, height: u32) -> Result<(), RenderError> {
    let file = std::fs::File::create(path)
        .map_err(|e| RenderError::Output(format!("{}: {e}", path.display())))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc
        .write_header()
        .map_err(|e| RenderError::Output(format!("{}: {e}", path.display())))?;
    w.write_image_data(rgb)
        .map_err(|e| RenderError::Output(format!("{}: {e}", path.display())))
}

/// Reads a PNG as RGB8 (for golden-image comparisons).
pub fn read_png(path: &Path) -> Result<(Vec<u8>, u32, u32), RenderError> {
    let file = std::fs::File::open(path)
        .map_err(|e| RenderError::Output(format!("{}: {e}", path.display())))?;
    let mut dec = png::Decoder::new(std::io::BufReader::new(file));
    dec.set_transformations(png::Transformations::EXPAND);
    let mut reader = dec
        .read_info()
        .map_err(|e| RenderError::Output(format!("{}: {e}", path.display())))?;
    let mut buf = vec![0; reader.output_buffer_size().unwrap_or(0)];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| RenderError::Output(format!("{}: {e}", path.display())))?;
    let data = &buf[..info.buffer_size()];
    let rgb = match info.color_type {
        png::ColorType::Rgb => data.to_vec(),
        png::ColorType::Rgba => data.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
        other => {
            return Err(RenderError::Output(format!(
                "{}: unsupported PNG colour type {other:?}",
                path.display()
            )));
        }
    };
    Ok((rgb, info.width, info.height))
}

/// RGBA8 → RGB8.
pub fn rgba_to_rgb(rgba: &[u8]) -> Vec<u8> {
    rgba.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect()
}

/// An H.264 MP4 encoder: ffmpeg reading raw RGB frames on its standard input.
pub struct Mp4Writer {
    child: Child,
    path: PathBuf,
    frame_bytes: usize,
    frames: usize,
}

impl Mp4Writer {
    /// Starts ffmpeg writing `path` at `fps` frames per second. Fails with what to install
    /// when ffmpeg is not on PATH.
    pub fn new(path: &Path, width: u32, height: u32, fps: u32) -> Result<Self, RenderError> {
        if !width.is_multiple_of(2) || !height.is_multiple_of(2) {
            return Err(RenderError::Output(format!(
                "H.264 (yuv420p) needs even dimensions, got {width}×{height}"
            )));
        }
        let child = Command::new("ffmpeg")
            .args(["-hide_banner", "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s"])
            .arg(format!("{width}x{height}"))
            .args(["-r", &fps.to_string(), "-i", "-", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-movflags", "+faststart"])
            .arg(path)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                RenderError::Output(format!(
                    "cannot start ffmpeg ({e}): install it (Debian/Ubuntu: `apt-get install ffmpeg`), or write PNG frames with --frames DIR"
                ))
            })?;
        Ok(Self {
            child,
            path: path.to_path_buf(),
            frame_bytes: (width * height * 3) as usize,
            frames: 0,
        })
    }

    /// Appends one RGB8 frame.
    pub fn write(&mut self, rgb: &[u8]) -> Result<(), RenderError> {
        if rgb.len() != self.frame_bytes {
            return Err(RenderError::Output(format!(
                "frame of {} bytes, expected {}",
                rgb.len(),
                self.frame_bytes
            )));
        }
        let stdin = self
            .child
            .stdin
            .as_mut()
            .ok_or_else(|| RenderError::Output("ffmpeg's input is closed".into()))?;
        stdin
            .write_all(rgb)
            .map_err(|e| RenderError::Output(format!("writing to ffmpeg: {e}")))?;
        self.frames += 1;
        Ok(())
    }

    /// Closes the stream and waits for ffmpeg; returns the number of frames written.
    pub fn finish(mut self) -> Result<usize, RenderError> {
        drop(self.child.stdin.take());
        let out = self
            .child
            .wait_with_output()
            .map_err(|e| RenderError::Output(format!("ffmpeg: {e}")))?;
        if !out.status.success() {
            return Err(RenderError::Output(format!(
                "ffmpeg failed writing {}: {}",
                self.path.display(),
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
        Ok(self.frames)
    }
}
