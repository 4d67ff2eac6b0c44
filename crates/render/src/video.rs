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

/// An H.264 MP4 writer: ffmpeg reading raw RGB frames on its standard input when ffmpeg is on
/// PATH (the convention users expect), else the bundled encoder (cargo feature
/// `bundled-encoder`). `FORCETRACK_ENCODER=ffmpeg|bundled` forces one.
pub enum Mp4Writer {
    /// Through an ffmpeg pipe.
    Ffmpeg(FfmpegWriter),
    /// openh264 and an MP4 muxer, in process.
    #[cfg(feature = "bundled-encoder")]
    Bundled(Box<BundledWriter>),
}

#[cfg(feature = "bundled-encoder")]
pub use bundled::BundledWriter;

impl Mp4Writer {
    /// Starts writing `path` at `fps` frames per second.
    pub fn new(path: &Path, width: u32, height: u32, fps: u32) -> Result<Self, RenderError> {
        if !width.is_multiple_of(2) || !height.is_multiple_of(2) {
            return Err(RenderError::Output(format!(
                "H.264 (yuv420p) needs even dimensions, got {width}×{height}"
            )));
        }
        #[cfg(feature = "bundled-encoder")]
        let choice = std::env::var("FORCETRACK_ENCODER").unwrap_or_default();
        #[cfg(feature = "bundled-encoder")]
        if choice == "bundled" {
            return Ok(Self::Bundled(Box::new(BundledWriter::new(
                path, width, height, fps,
            )?)));
        }
        match FfmpegWriter::new(path, width, height, fps) {
            Ok(w) => Ok(Self::Ffmpeg(w)),
            #[cfg(feature = "bundled-encoder")]
            Err(_) if choice != "ffmpeg" => Ok(Self::Bundled(Box::new(BundledWriter::new(
                path, width, height, fps,
            )?))),
            Err(e) => Err(e),
        }
    }

    /// Which encoder is in use.
    pub fn encoder(&self) -> &'static str {
        match self {
            Self::Ffmpeg(_) => "ffmpeg",
            #[cfg(feature = "bundled-encoder")]
            Self::Bundled(_) => "bundled openh264",
        }
    }

    /// Appends one RGB8 frame.
    pub fn write(&mut self, rgb: &[u8]) -> Result<(), RenderError> {
        match self {
            Self::Ffmpeg(w) => w.write(rgb),
            #[cfg(feature = "bundled-encoder")]
            Self::Bundled(w) => w.write(rgb),
        }
    }

    /// Finishes the file; returns the number of frames written.
    pub fn finish(self) -> Result<usize, RenderError> {
        match self {
            Self::Ffmpeg(w) => w.finish(),
            #[cfg(feature = "bundled-encoder")]
            Self::Bundled(w) => w.finish(),
        }
    }
}

/// ffmpeg reading raw RGB frames on its standard input.
pub struct FfmpegWriter {
    child: Child,
    path: PathBuf,
    frame_bytes: usize,
    frames: usize,
}

impl FfmpegWriter {
    /// Starts ffmpeg writing `path` at `fps` frames per second. Fails with what to install
    /// when ffmpeg is not on PATH.
    pub fn new(path: &Path, width: u32, height: u32, fps: u32) -> Result<Self, RenderError> {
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
                    "cannot start ffmpeg ({e}): install it (Debian/Ubuntu: `apt-get install ffmpeg`), build with `--features bundled-encoder`, or write PNG frames with --frames DIR"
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

#[cfg(feature = "bundled-encoder")]
mod bundled {
    //! openh264 (H.264 baseline) into an MP4 (AVC track, length-prefixed NAL units).

    use std::path::{Path, PathBuf};

    use openh264::encoder::{BitRate, Encoder, EncoderConfig, FrameRate};
    use openh264::formats::{RgbSliceU8, YUVBuffer};

    use crate::renderer::RenderError;

    /// openh264 into an MP4 file, in process.
    pub struct BundledWriter {
        encoder: Encoder,
        path: PathBuf,
        width: u32,
        height: u32,
        fps: u32,
        /// Samples: (AVCC bytes, is a key frame).
        samples: Vec<(Vec<u8>, bool)>,
        sps: Option<Vec<u8>>,
        pps: Option<Vec<u8>>,
    }

    fn err(e: impl std::fmt::Display) -> RenderError {
        RenderError::Output(format!("bundled encoder: {e}"))
    }

    /// Strips an Annex-B start code.
    fn payload(nal: &[u8]) -> &[u8] {
        if nal.starts_with(&[0, 0, 0, 1]) {
            &nal[4..]
        } else if nal.starts_with(&[0, 0, 1]) {
            &nal[3..]
        } else {
            nal
        }
    }

    impl BundledWriter {
        /// Starts an encoder for `path`; the file is written by [`Self::finish`].
        pub fn new(path: &Path, width: u32, height: u32, fps: u32) -> Result<Self, RenderError> {
            let config = EncoderConfig::new()
                .bitrate(
                    BitRate::from_bps(4_000_000 * (width * height) / (1280 * 720))
                        .max(BitRate::from_bps(300_000)),
                )
                .max_frame_rate(FrameRate::from_hz(fps as f32));
            let encoder = Encoder::with_api_config(openh264::OpenH264API::from_source(), config)
                .map_err(err)?;
            Ok(Self {
                encoder,
                path: path.to_path_buf(),
                width,
                height,
                fps,
                samples: Vec::new(),
                sps: None,
                pps: None,
            })
        }

        /// Encodes one RGB8 frame.
        pub fn write(&mut self, rgb: &[u8]) -> Result<(), RenderError> {
            let (w, h) = (self.width as usize, self.height as usize);
            if rgb.len() != w * h * 3 {
                return Err(err(format!(
                    "frame of {} bytes, expected {}",
                    rgb.len(),
                    w * h * 3
                )));
            }
            let yuv = YUVBuffer::from_rgb8_source(RgbSliceU8::new(rgb, (w, h)));
            let stream = self.encoder.encode(&yuv).map_err(err)?;
            let mut sample = Vec::new();
            let mut key = false;
            for l in 0..stream.num_layers() {
                let Some(layer) = stream.layer(l) else {
                    continue;
                };
                for n in 0..layer.nal_count() {
                    let Some(nal) = layer.nal_unit(n) else {
                        continue;
                    };
                    let p = payload(nal);
                    match p.first().map(|b| b & 0x1f) {
                        Some(7) => self.sps = Some(p.to_vec()),
                        Some(8) => self.pps = Some(p.to_vec()),
                        Some(t) => {
                            key |= t == 5;
                            sample.extend((p.len() as u32).to_be_bytes());
                            sample.extend_from_slice(p);
                        }
                        None => {}
                    }
                }
            }
            self.samples.push((sample, key));
            Ok(())
        }

        /// Muxes the frames into the MP4; returns their number.
        pub fn finish(self) -> Result<usize, RenderError> {
            let (Some(sps), Some(pps)) = (self.sps, self.pps) else {
                return Err(err("the encoder produced no SPS/PPS (no frames?)"));
            };
            let file = std::fs::File::create(&self.path)
                .map_err(|e| err(format!("{}: {e}", self.path.display())))?;
            let config = mp4::Mp4Config {
                major_brand: "isom".parse().map_err(err)?,
                minor_version: 512,
                compatible_brands: ["isom", "iso2", "avc1", "mp41"]
                    .iter()
                    .filter_map(|b| b.parse().ok())
                    .collect(),
                timescale: 1000,
            };
            let mut mp4 =
                mp4::Mp4Writer::write_start(std::io::BufWriter::new(file), &config).map_err(err)?;
            let timescale = self.fps * 1000;
            mp4.add_track(&mp4::TrackConfig {
                track_type: mp4::TrackType::Video,
                timescale,
                language: "und".into(),
                media_conf: mp4::MediaConfig::AvcConfig(mp4::AvcConfig {
                    width: self.width as u16,
                    height: self.height as u16,
                    seq_param_set: sps,
                    pic_param_set: pps,
                }),
            })
            .map_err(err)?;
            let n = self.samples.len();
            for (i, (bytes, key)) in self.samples.into_iter().enumerate() {
                mp4.write_sample(
                    1,
                    &mp4::Mp4Sample {
                        start_time: i as u64 * 1000,
                        duration: 1000,
                        rendering_offset: 0,
                        is_sync: key,
                        bytes: bytes::Bytes::from(bytes),
                    },
                )
                .map_err(err)?;
            }
            mp4.write_end().map_err(err)?;
            Ok(n)
        }
    }
}
