//! Reading frames back from the GPU through staging buffers, mapped asynchronously: the
//! renderer copies frame i into one and draws frame i+1 while the caller maps frame i,
//! copies it out and works on it, so that the CPU's work on a frame (copy, overlay,
//! encoding) overlaps the GPU's (on a software adapter, other CPU threads') on the next.

use std::collections::VecDeque;
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use crate::error::RenderError;

/// The pixel layout a frame is copied out in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pixels {
    /// 4 bytes a pixel, as rendered.
    Rgba,
    /// 3 bytes a pixel (alpha dropped), what the overlay, PNG and video writers take.
    Rgb,
}

type MapResult = Result<(), wgpu::BufferAsyncError>;

/// One staging buffer and, while a frame is in flight in it, its submission and the
/// map callback's answer.
struct Slot {
    buffer: wgpu::Buffer,
    pending: Option<(wgpu::SubmissionIndex, Receiver<MapResult>)>,
}

/// The staging buffers of one frame size.
pub(crate) struct Readback {
    slots: Vec<Slot>,
    /// The slots in flight, oldest first.
    order: VecDeque<usize>,
    width: u32,
    height: u32,
    /// Bytes per row in the staging buffers (a multiple of 256).
    row: u32,
}

fn readback_error(e: impl std::fmt::Display) -> RenderError {
    RenderError::Readback(e.to_string())
}

impl Readback {
    /// `depth` staging buffers for `width`×`height` RGBA8 frames.
    pub(crate) fn new(device: &wgpu::Device, width: u32, height: u32, depth: usize) -> Self {
        let row = (width * 4).div_ceil(256) * 256;
        let slots = (0..depth)
            .map(|_| Slot {
                buffer: device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("forcetrack readback"),
                    size: u64::from(row) * u64::from(height),
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                }),
                pending: None,
            })
            .collect();
        Self {
            slots,
            order: VecDeque::new(),
            width,
            height,
            row,
        }
    }

    /// The number of frames submitted and not yet received.
    pub(crate) fn in_flight(&self) -> usize {
        self.order.len()
    }

    /// A staging buffer with no frame in it, if any.
    pub(crate) fn free_slot(&self) -> Option<usize> {
        self.slots.iter().position(|s| s.pending.is_none())
    }

    /// Records the copy of `texture` into staging buffer `slot`.
    pub(crate) fn record_copy(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        texture: &wgpu::Texture,
        slot: usize,
    ) {
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.slots[slot].buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
    }

    /// Marks `slot` in flight in `submission`: asks for it to be mapped once the GPU is done.
    pub(crate) fn submitted(&mut self, slot: usize, submission: wgpu::SubmissionIndex) {
        let (tx, rx) = channel();
        self.slots[slot]
            .buffer
            .slice(..)
            .map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
        self.slots[slot].pending = Some((submission, rx));
        self.order.push_back(slot);
    }

    /// Waits for the oldest frame in flight and copies it into `out` (resized to fit) as
    /// `pixels`, rows top to bottom. Returns false (and leaves `out` alone) when no frame is
    /// in flight, else the time spent waiting for the GPU and the time spent copying.
    pub(crate) fn receive(
        &mut self,
        device: &wgpu::Device,
        out: &mut Vec<u8>,
        pixels: Pixels,
    ) -> Result<Option<(Duration, Duration)>, RenderError> {
        let Some(slot) = self.order.pop_front() else {
            return Ok(None);
        };
        let clock = Instant::now();
        let (submission, rx) = self.slots[slot]
            .pending
            .take()
            .ok_or_else(|| readback_error("a frame in flight has no submission"))?;
        device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(submission),
                timeout: None,
            })
            .map_err(readback_error)?;
        rx.recv().map_err(readback_error)?.map_err(readback_error)?;
        let waited = clock.elapsed();
        let buffer = &self.slots[slot].buffer;
        {
            let view = buffer
                .slice(..)
                .get_mapped_range()
                .map_err(readback_error)?;
            self.copy_out(&view, out, pixels);
        }
        buffer.unmap();
        Ok(Some((waited, clock.elapsed() - waited)))
    }

    /// The mapped staging buffer (rows `self.row` bytes apart) into `out`, row by row.
    fn copy_out(&self, mapped: &[u8], out: &mut Vec<u8>, pixels: Pixels) {
        let (w, h) = (self.width as usize, self.height as usize);
        let bpp = match pixels {
            Pixels::Rgba => 4,
            Pixels::Rgb => 3,
        };
        out.resize(w * h * bpp, 0);
        let rows = mapped
            .chunks(self.row as usize)
            .zip(out.chunks_exact_mut(w * bpp));
        for (src, dst) in rows {
            let src = &src[..w * 4];
            match pixels {
                Pixels::Rgba => dst.copy_from_slice(src),
                Pixels::Rgb => {
                    for (d, s) in dst.chunks_exact_mut(3).zip(src.chunks_exact(4)) {
                        d.copy_from_slice(&s[..3]);
                    }
                }
            }
        }
    }
}
