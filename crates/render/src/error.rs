//! The renderer's errors (their own module: the renderer and its readback both return them).

/// What can go wrong.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No GPU or software adapter.
    #[error(
        "no graphics adapter found ({0}). Headless machines need a software one: on Debian/Ubuntu `apt-get install mesa-vulkan-drivers libvulkan1` (Vulkan lavapipe) or `libegl1 libegl-mesa0 libgl1-mesa-dri` (GL llvmpipe)"
    )]
    NoAdapter(String),
    /// The adapter refused a device.
    #[error("the graphics adapter refused a device: {0}")]
    Device(String),
    /// Reading a frame back failed.
    #[error("reading the frame back failed: {0}")]
    Readback(String),
    /// Writing a file or running the encoder failed.
    #[error("{0}")]
    Output(String),
    /// A frame was submitted while every staging buffer held one not yet received.
    #[error("{0} frames are in flight already: receive one before submitting another")]
    InFlight(usize),
}
