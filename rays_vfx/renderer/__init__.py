"""Arrays and a DPSF bank to an image, no files: depth planes, layers, fill, convolution, visibility, compositing."""
