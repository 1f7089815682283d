"""A second image model, written apart from `worlds.imaging.render` and the PCB renderer, so that vision
figures are not only measured on the images of the model the algorithms were developed against.

It shares no rendering code with the first model (only the geometry of what is where: `CameraView`,
`PlacedPart`, the laser mount's rays) and takes other routes on purpose:

- coverage by scanlines (16 sample rows per pixel, exact covered length along each), where the
  first model integrates the signed area of every edge piece;
- parts with rounded corners (a fillet on every corner, as a punched or milled part has);
- a point-spread function of a Gaussian and a defocus disc, and motion blur along a short line;
- illumination as the cos^4 law of natural vignetting times a linear gradient, not a quadratic fall-off;
- textured surfaces: a woven table cloth, a diffuser's grain, brushed metal; for boards solder mask,
  pads, silkscreen and vias drawn here, not the PCB world's texture;
- photon noise drawn as Poisson electrons of a finite full well, read noise, 8-bit saturation and,
  where a camera sends MJPEG, JPEG compression with 4:2:0 chroma;
- laser spots with speckle (a random phase screen's intensity), sub-surface halo, red-channel
  saturation with leakage into green and blue, lasers that are not exactly symmetric, and a
  slightly rolled camera.

Everything is deterministic from the `numpy.random.Generator` passed in. Station simulations pick it
with ``[sim] image_model = "independent"``.
"""

IMAGE_MODELS = ("own", "independent")
