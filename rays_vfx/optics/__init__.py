"""Optics as mathematics: Zernike polynomials, wavefronts, thin and real lenses, eyes and the prescriptions
they wear."""
